#include "core/io/image.h"

#include <filesystem>
#include <string>
#include <vector>

#include "core/io/file.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::io {
namespace {

std::string Encode(const cv::Mat& image, const std::string& ext) {
  std::vector<uchar> buffer;
  cv::imencode(ext, image, buffer);
  return std::string(buffer.begin(), buffer.end());
}

TEST(ImageTest, DecodesPngLosslessly) {
  cv::Mat image(7, 5, CV_8UC3);
  cv::randu(image, 0, 255);
  absl::StatusOr<cv::Mat> decoded = DecodeImage(Encode(image, ".png"));
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->size(), image.size());
  EXPECT_EQ(cv::norm(*decoded, image, cv::NORM_INF), 0.0);
}

TEST(ImageTest, GreyPngBecomesThreeChannels) {
  cv::Mat grey(4, 6, CV_8UC1, cv::Scalar(42));
  absl::StatusOr<cv::Mat> decoded = DecodeImage(Encode(grey, ".png"));
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->type(), CV_8UC3);
  EXPECT_EQ(decoded->at<cv::Vec3b>(0, 0), cv::Vec3b(42, 42, 42));
}

TEST(ImageTest, RejectsBadBytes) {
  struct Case {
    std::string bytes;
    std::string why;
  };
  const std::string png =
      Encode(cv::Mat(8, 8, CV_8UC3, cv::Scalar(1, 2, 3)), ".png");
  const Case cases[] = {
      {"", "empty"},
      {"GIF89a....", "not jpeg/png"},
      {png.substr(0, 20), "truncated png"},
      {std::string("\xFF\xD8\xFF\xE0garbage", 11), "corrupt jpeg"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<cv::Mat> decoded = DecodeImage(c.bytes);
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument)
        << c.why;
  }
}

// Sets the big-endian 16/32-bit field at `at` of `bytes`.
void Poke(std::string& bytes, size_t at, uint32_t value, int width) {
  for (int k = 0; k < width; ++k) {
    bytes[at + k] = static_cast<char>(value >> (8 * (width - 1 - k)));
  }
}

// Offset of the first SOF0 segment's length field in a baseline JPEG.
size_t Sof0(const std::string& jpeg) {
  const size_t marker = jpeg.find("\xFF\xC0");
  EXPECT_NE(marker, std::string::npos);
  return marker + 2;
}

TEST(ImageTest, DeclaredSizeIsReadFromTheHeader) {
  const cv::Mat image(23, 37, CV_8UC3, cv::Scalar(9, 8, 7));
  for (const char* ext : {".png", ".jpg"}) {
    absl::StatusOr<cv::Size> size = DeclaredImageSize(Encode(image, ext));
    ASSERT_TRUE(size.ok()) << ext << ": " << size.status();
    EXPECT_EQ(*size, cv::Size(37, 23)) << ext;
  }
  EXPECT_FALSE(DeclaredImageSize("\xFF\xD8\xFF\xE0\x00\x10JFIF").ok());
  EXPECT_FALSE(DeclaredImageSize("\x89PNG\r\n\x1A\n").ok());
}

// Found by tests/fuzz (corpus/image/oom-jpeg-35152x19984): 179 bytes of JPEG
// declaring 35152 x 19984 made imdecode allocate 2.1 GB. The declared size
// is now checked before decoding, for JPEG and PNG alike.
TEST(ImageTest, RejectsADeclaredSizeAboveTheLimitBeforeDecoding) {
  const cv::Mat image(16, 16, CV_8UC3, cv::Scalar(1, 2, 3));
  std::string jpeg = Encode(image, ".jpg");
  const size_t sof = Sof0(jpeg);
  Poke(jpeg, sof + 3, 19984, 2);  // height
  Poke(jpeg, sof + 5, 35152, 2);  // width
  std::string png = Encode(image, ".png");
  Poke(png, 16, 1 << 16, 4);  // width 65536 x height 2^12: 2^28 pixels
  Poke(png, 20, 1 << 12, 4);
  for (const std::string* bytes : {&jpeg, &png}) {
    absl::StatusOr<cv::Mat> decoded = DecodeImage(*bytes);
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(decoded.status().message().find("more than the limit"),
              absl::string_view::npos)
        << decoded.status();
  }
}

// A robot's frame cut by a dropped link or a full disk: OpenCV decodes what
// is there and fills the rest with grey, printing only "Corrupt JPEG data:
// premature end of data segment". Such frames were stored, picked and
// propagated; they must not decode.
TEST(ImageTest, RejectsTruncatedAndHeaderOnlyJpegs) {
  const std::string jpeg = testing::NoiseJpeg(96, 64, 7);
  ASSERT_TRUE(DecodeImage(jpeg).ok());
  const std::string headers = testing::JpegHeadersOnly(jpeg);
  ASSERT_LT(headers.size(), 1000u);              // the "700-byte JPEG"
  ASSERT_TRUE(DeclaredImageSize(headers).ok());  // looks fine to a header check
  struct Case {
    std::string bytes;
    const char* why;
    const char* says;  // libjpeg's complaint, quoted
  };
  const Case cases[] = {
      {testing::CutJpeg(jpeg, jpeg.size() / 2), "cut in half",
       "Premature end of JPEG file"},
      {testing::CutJpeg(jpeg, jpeg.size() / 2) + "\xFF\xD9",
       "cut in half, end marker written", "premature end of data segment"},
      {testing::CutJpeg(jpeg, jpeg.size() - 2), "EOI missing",
       "Premature end of JPEG file"},
      {headers, "headers only", "Premature end of JPEG file"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<cv::Mat> decoded = DecodeImage(c.bytes);
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument)
        << c.why;
    EXPECT_NE(decoded.status().message().find(c.says), absl::string_view::npos)
        << c.why << ": " << decoded.status();
  }
}

TEST(ImageTest, RejectsAPngCutShort) {
  const std::string png = testing::NoisePng(96, 64, 7);
  for (size_t kept : {png.size() / 2, png.size() - 12}) {
    absl::StatusOr<cv::Mat> decoded = DecodeImage(png.substr(0, kept));
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument)
        << kept << " of " << png.size() << " bytes";
  }
}

// Extraneous bytes before a marker are a warning many UVC cameras trigger
// on every frame; the image itself is whole, so it decodes.
TEST(ImageTest, AcceptsExtraneousBytesBeforeTheEndMarker) {
  const std::string jpeg = testing::NoiseJpeg(96, 64, 7);
  ASSERT_EQ(jpeg.substr(jpeg.size() - 2), "\xFF\xD9");
  std::string padded = jpeg.substr(0, jpeg.size() - 2) + std::string(5, '\x00');
  padded += "\xFF\xD9";
  absl::StatusOr<cv::Mat> decoded = DecodeImage(padded);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  absl::StatusOr<cv::Mat> original = DecodeImage(jpeg);
  ASSERT_TRUE(original.ok());
  EXPECT_EQ(cv::norm(*decoded, *original, cv::NORM_INF), 0.0);
}

TEST(ImageTest, HonoursACallersPixelLimit) {
  const std::string jpeg = testing::NoiseJpeg(40, 30, 1);  // 1200 pixels
  EXPECT_TRUE(DecodeImage(jpeg, 1200).ok());
  absl::StatusOr<cv::Mat> refused = DecodeImage(jpeg, 1199);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find(
                "declares 40x30 = 1200 pixels, more than the limit of 1199"),
            absl::string_view::npos)
      << refused.status();
  // 11000 x 11000 is under 2^27 but over the default frame limit; the
  // patched header is refused before any decoding.
  const std::string huge = testing::JpegDeclaring(jpeg, 11000, 11000);
  absl::StatusOr<cv::Mat> big = DecodeImage(huge, kDefaultMaxFramePixels);
  EXPECT_EQ(big.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(big.status().message().find("121000000 pixels"),
            absl::string_view::npos)
      << big.status();
}

TEST(ImageTest, SniffsFormat) {
  EXPECT_EQ(SniffImageFormat(Encode(cv::Mat(2, 2, CV_8UC3), ".jpg")),
            ImageFormat::kJpeg);
  EXPECT_EQ(SniffImageFormat(Encode(cv::Mat(2, 2, CV_8UC3), ".png")),
            ImageFormat::kPng);
  EXPECT_EQ(SniffImageFormat("xx"), ImageFormat::kUnknown);
}

TEST(ImageTest, ReadsRealDavisFrame) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<cv::Mat> image =
      ReadImageFile(data / "davis2016/JPEGImages/480p/blackswan/00000.jpg");
  ASSERT_TRUE(image.ok()) << image.status();
  EXPECT_EQ(image->cols, 854);
  EXPECT_EQ(image->rows, 480);
}

TEST(ImageTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadImageFile("/nonexistent/x.png").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace transeg::io
