#include "core/io/image.h"

#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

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
