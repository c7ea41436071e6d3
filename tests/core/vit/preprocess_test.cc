// File: tests/core/vit/preprocess_test.cc
#include "core/vit/preprocess.h"

#include "gtest/gtest.h"

namespace transeg::vit {
namespace {

TEST(PreprocessTest, NormalisesRgbAndCropsTopLeft) {
  cv::Mat bgr(19, 21, CV_8UC3, cv::Scalar(10, 20, 30));  // B, G, R
  bgr.at<cv::Vec3b>(0, 0) = cv::Vec3b(255, 0, 128);
  bgr.at<cv::Vec3b>(18, 20) = cv::Vec3b(1, 1, 1);  // cropped away
  auto t = PreprocessImage(bgr, 8, {});
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->height, 16);
  EXPECT_EQ(t->width, 16);
  ASSERT_EQ(t->values.size(), 3u * 16 * 16);
  const size_t plane = 16 * 16;
  // Pixel (0,0): R=128, G=0, B=255.
  EXPECT_FLOAT_EQ(t->values[0], (128 / 255.0f - 0.485f) / 0.229f);
  EXPECT_FLOAT_EQ(t->values[plane], (0 / 255.0f - 0.456f) / 0.224f);
  EXPECT_FLOAT_EQ(t->values[2 * plane], (255 / 255.0f - 0.406f) / 0.225f);
  // Pixel (1,1) is the fill colour R=30.
  EXPECT_FLOAT_EQ(t->values[17], (30 / 255.0f - 0.485f) / 0.229f);
}

TEST(PreprocessTest, RgbInputKeepsOrder) {
  cv::Mat rgb(8, 8, CV_8UC3, cv::Scalar(30, 20, 10));
  PreprocessOptions options;
  options.input_is_bgr = false;
  auto t = PreprocessImage(rgb, 8, options);
  ASSERT_TRUE(t.ok());
  EXPECT_FLOAT_EQ(t->values[0], (30 / 255.0f - 0.485f) / 0.229f);
}

TEST(PreprocessTest, BilinearResize) {
  PreprocessOptions options;
  options.resize = ResizePolicy::kBilinear;
  options.height = 40;
  options.width = 56;
  auto t = PreprocessImage(cv::Mat(100, 30, CV_8UC3, cv::Scalar::all(7)), 16,
                           options);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->height, 32);
  EXPECT_EQ(t->width, 48);
}

TEST(PreprocessTest, DavisPolicy) {
  EXPECT_EQ(DavisResizeTarget(480, 854, 480), cv::Size(832, 480));
  EXPECT_EQ(DavisResizeTarget(1080, 1920, 480), cv::Size(832, 480));
  EXPECT_EQ(DavisResizeTarget(854, 480, 480), cv::Size(480, 832));
  EXPECT_EQ(DavisResizeTarget(500, 500, 480),
            cv::Size(448, 480));  // 480//64*64
  // Rounded to the patch: DINO's p = 8 and 16 change nothing, DINOv2's 14
  // does (480 = 34 * 14 + 4, 832 = 59 * 14 + 6).
  EXPECT_EQ(DavisResizeTarget(1080, 1920, 480, 8), cv::Size(832, 480));
  EXPECT_EQ(DavisResizeTarget(1080, 1920, 480, 16), cv::Size(832, 480));
  EXPECT_EQ(DavisResizeTarget(1080, 1920, 480, 14), cv::Size(826, 476));
  EXPECT_EQ(DavisResizeTarget(854, 480, 480, 14), cv::Size(476, 826));
  PreprocessOptions options;
  options.resize = ResizePolicy::kDavisShortSide;
  auto t = PreprocessImage(cv::Mat(480, 854, CV_8UC3, cv::Scalar::all(9)), 8,
                           options);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->height, 480);
  EXPECT_EQ(t->width, 832);
  t = PreprocessImage(cv::Mat(480, 854, CV_8UC3, cv::Scalar::all(9)), 14,
                      options);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->height, 476);
  EXPECT_EQ(t->width, 826);
}

TEST(PreprocessTest, BadImagesAreErrors) {
  const PreprocessOptions none;
  EXPECT_EQ(PreprocessImage(cv::Mat(), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PreprocessImage(cv::Mat(7, 7, CV_8UC3), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PreprocessImage(cv::Mat(100, 7, CV_8UC3), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PreprocessImage(cv::Mat(16, 16, CV_8UC1), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PreprocessImage(cv::Mat(16, 16, CV_8UC4), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PreprocessImage(cv::Mat(16, 16, CV_16UC3), 8, none).status().code(),
            absl::StatusCode::kInvalidArgument);
  PreprocessOptions tiny;
  tiny.resize = ResizePolicy::kBilinear;
  tiny.height = 4;
  tiny.width = 400;
  EXPECT_EQ(PreprocessImage(cv::Mat(64, 64, CV_8UC3), 8, tiny).status().code(),
            absl::StatusCode::kInvalidArgument);
  tiny.height = 0;
  EXPECT_EQ(PreprocessImage(cv::Mat(64, 64, CV_8UC3), 8, tiny).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::vit
