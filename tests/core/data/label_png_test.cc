#include "core/data/label_png.h"

#include <zlib.h>

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::data {
namespace {

TEST(LabelPngTest, PaletteRoundTripKeepsIndices) {
  transeg::testing::ScopedTempDir dir;
  cv::Mat ids(5, 7, CV_8UC1);
  for (int i = 0; i < ids.rows * ids.cols; ++i) ids.data[i] = i % 4;
  const auto path = dir.path() / "labels.png";
  ASSERT_TRUE(WriteIndexedPng(path, ids, DavisPalette()).ok());
  absl::StatusOr<IndexedLabels> read = ReadIndexedPng(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(cv::norm(read->ids, ids, cv::NORM_INF), 0.0);
  ASSERT_EQ(read->palette.size(), 256u);
  EXPECT_EQ(read->palette[1], (Rgb{128, 0, 0}));
  // OpenCV's imread expands the palette: the reason this module exists.
  cv::Mat expanded = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(expanded.channels(), 3);
}

// A grey PNG whose IHDR declares `width` x `height` (CRC fixed up, so that
// libpng accepts the header) over the image data of an 8x8 one.
std::string PngDeclaring(uint32_t width, uint32_t height) {
  std::vector<uchar> buffer;
  cv::imencode(".png", cv::Mat(8, 8, CV_8UC1, cv::Scalar(1)), buffer);
  std::string png(buffer.begin(), buffer.end());
  for (int k = 0; k < 4; ++k) {
    png[16 + k] = static_cast<char>(width >> (24 - 8 * k));
    png[20 + k] = static_cast<char>(height >> (24 - 8 * k));
  }
  const uint32_t crc = static_cast<uint32_t>(
      crc32(0, reinterpret_cast<const Bytef*>(png.data() + 12), 17));
  for (int k = 0; k < 4; ++k)
    png[29 + k] = static_cast<char>(crc >> (24 - 8 * k));
  return png;
}

// A 25-byte header must not make the decoder allocate what it declares
// (the decompression bomb tests/fuzz found for JPEG, in the PNG id reader).
TEST(LabelPngTest, RejectsADeclaredSizeAboveTheLimitBeforeAllocating) {
  absl::StatusOr<IndexedLabels> bomb =
      DecodeIndexedPng(PngDeclaring(65536, 4096));
  EXPECT_EQ(bomb.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bomb.status().message().find("more pixels than the limit"),
            absl::string_view::npos)
      << bomb.status();
  // Under the limit the same trick only fails for the missing data.
  absl::StatusOr<IndexedLabels> short_data =
      DecodeIndexedPng(PngDeclaring(64, 64));
  EXPECT_EQ(short_data.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(short_data.status().message().find("more pixels than the limit"),
            absl::string_view::npos)
      << short_data.status();
}

TEST(LabelPngTest, GreyRoundTrip) {
  transeg::testing::ScopedTempDir dir;
  cv::Mat ids(3, 4, CV_8UC1, cv::Scalar(33));
  ids.at<std::uint8_t>(2, 3) = 255;
  const auto path = dir.path() / "grey.png";
  ASSERT_TRUE(WriteIndexedPng(path, ids, {}).ok());
  absl::StatusOr<IndexedLabels> read = ReadIndexedPng(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(read->palette.empty());
  EXPECT_EQ(cv::norm(read->ids, ids, cv::NORM_INF), 0.0);
}

TEST(LabelPngTest, RejectsColourAndGarbage) {
  std::vector<uchar> buffer;
  cv::imencode(".png", cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3)), buffer);
  absl::StatusOr<IndexedLabels> colour =
      DecodeIndexedPng(std::string(buffer.begin(), buffer.end()));
  EXPECT_EQ(colour.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(colour.status().message()).find("colour"),
            std::string::npos);
  const std::string truncated(buffer.begin(), buffer.begin() + 40);
  EXPECT_EQ(DecodeIndexedPng(truncated).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(DecodeIndexedPng("not a png").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadIndexedPng("/nonexistent/x.png").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(LabelPngTest, DavisPaletteMatchesOfficialColourMap) {
  const std::vector<Rgb>& p = DavisPalette();
  ASSERT_EQ(p.size(), 256u);
  EXPECT_EQ(p[0], (Rgb{0, 0, 0}));
  EXPECT_EQ(p[2], (Rgb{0, 128, 0}));
  EXPECT_EQ(p[3], (Rgb{128, 128, 0}));
  EXPECT_EQ(p[4], (Rgb{0, 0, 128}));
  EXPECT_EQ(p[255], (Rgb{224, 224, 192}));
}

TEST(LabelPngTest, ReadsRealOsvosPaletteResult) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<IndexedLabels> read =
      ReadIndexedPng(data / "davis2016/osvos-results/blackswan/00010.png");
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->ids.size(), cv::Size(854, 480));
  double lo = 0, hi = 0;
  cv::minMaxLoc(read->ids, &lo, &hi);
  EXPECT_EQ(lo, 0);
  EXPECT_EQ(hi, 1);  // object = 1, as the data README says
  ASSERT_GE(read->palette.size(), 2u);
  EXPECT_EQ(read->palette[1], DavisPalette()[1]);
}

}  // namespace
}  // namespace transeg::data
