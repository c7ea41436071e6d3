// File: tests/core/features/builtin_feature_extractor_test.cc
#include "core/features/builtin_feature_extractor.h"

#include <random>
#include <thread>

#include "core/features/feature_extractor.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace transeg::features {
namespace {

using ::testing::HasSubstr;

cv::Mat RandomImage(int h, int w, uint32_t seed) {
  cv::Mat image(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(image, image, cv::Size(5, 5), 1.5);
  return image;
}

TEST(BuiltinFeatureExtractorTest, GridUnitRowsAndCrop) {
  auto extractor = BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok()) << extractor.status();
  // 70 x 45: cropped to 64 x 40, an 8 x 5 grid.
  absl::StatusOr<FeatureMap> map =
      (*extractor)->Extract(RandomImage(45, 70, 1));
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->grid_h, 5);
  EXPECT_EQ(map->grid_w, 8);
  EXPECT_EQ(map->patch_size, 8);
  ASSERT_EQ(map->patches.rows(), 40);
  ASSERT_EQ(map->patches.cols(), (*extractor)->dim());
  for (Eigen::Index r = 0; r < map->patches.rows(); ++r) {
    EXPECT_NEAR(map->patches.row(r).norm(), 1.0f, 1e-5f);
  }
  EXPECT_NEAR(map->global.norm(), 1.0f, 1e-5f);
}

// Extract reuses its thread's buffers: a frame of another size in between,
// or a fresh thread, gives the same features bit for bit.
TEST(BuiltinFeatureExtractorTest, ReusedBuffersChangeNoFeature) {
  auto extractor = BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  const cv::Mat image = RandomImage(96, 128, 3);
  absl::StatusOr<FeatureMap> first = (*extractor)->Extract(image);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE((*extractor)->Extract(RandomImage(200, 72, 4)).ok());
  absl::StatusOr<FeatureMap> again = (*extractor)->Extract(image);
  absl::StatusOr<FeatureMap> fresh_thread;
  std::thread([&] { fresh_thread = (*extractor)->Extract(image); }).join();
  ASSERT_TRUE(again.ok() && fresh_thread.ok());
  EXPECT_EQ((first->patches - again->patches).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ((first->patches - fresh_thread->patches).cwiseAbs().maxCoeff(),
            0.0f);
}

TEST(BuiltinFeatureExtractorTest, DeterministicAndPositionFree) {
  auto extractor = BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  const cv::Mat image = RandomImage(96, 128, 2);
  auto a = (*extractor)->Extract(image);
  auto b = (*extractor)->Extract(image);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ((a->patches - b->patches).cwiseAbs().maxCoeff(), 0.0f);
  // The same content shifted by 3 patches right gives the same features
  // away from the borders (no coordinate enters a feature).
  cv::Mat shifted(96, 128, CV_8UC3, cv::Scalar::all(0));
  image(cv::Rect(0, 0, 128 - 24, 96))
      .copyTo(shifted(cv::Rect(24, 0, 128 - 24, 96)));
  auto c = (*extractor)->Extract(shifted);
  ASSERT_TRUE(c.ok());
  for (int y = 4; y < 8; ++y) {
    for (int x = 4; x < 9; ++x) {
      const auto fa = a->patches.row(y * 16 + x);
      const auto fc = c->patches.row(y * 16 + x + 3);
      EXPECT_LT((fa - fc).cwiseAbs().maxCoeff(), 1e-4f) << y << "," << x;
    }
  }
}

TEST(BuiltinFeatureExtractorTest, SeparatesColoursAndTextures) {
  auto extractor = BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  // Left half green grass-like noise, right half plain blue sky.
  cv::Mat image(64, 128, CV_8UC3);
  cv::RNG rng(3);
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 128; ++x) {
      image.at<cv::Vec3b>(y, x) =
          x < 64 ? cv::Vec3b(30, static_cast<uint8_t>(rng.uniform(80, 160)), 40)
                 : cv::Vec3b(220, 160, 120);
    }
  }
  auto map = (*extractor)->Extract(image);
  ASSERT_TRUE(map.ok());
  const auto grass1 = map->patches.row(3 * 16 + 1);
  const auto grass2 = map->patches.row(5 * 16 + 3);
  const auto sky = map->patches.row(4 * 16 + 13);
  EXPECT_GT(grass1.dot(grass2), grass1.dot(sky) + 0.2f);
}

TEST(BuiltinFeatureExtractorTest, RejectsBadImagesAndOptions) {
  auto extractor = BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  EXPECT_EQ((*extractor)->Extract(cv::Mat()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ((*extractor)->Extract(cv::Mat(16, 16, CV_8UC1)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_THAT((*extractor)->Extract(RandomImage(7, 40, 4)).status().message(),
              HasSubstr("smaller than one"));
  BuiltinFeatureOptions options;
  options.patch_size = 1;
  EXPECT_FALSE(BuiltinFeatureExtractor::Create(options).ok());
  options = {};
  options.context_weight = -1.0f;
  EXPECT_FALSE(BuiltinFeatureExtractor::Create(options).ok());
}

TEST(CreateFeatureExtractorTest, BuiltinByNameAndMissingWeightFile) {
  for (const char* name : {"", "builtin"}) {
    auto extractor = CreateFeatureExtractor(name);
    ASSERT_TRUE(extractor.ok()) << extractor.status();
    EXPECT_EQ((*extractor)->name(), "builtin");
    EXPECT_EQ((*extractor)->patch_size(), 8);
  }
  auto missing = CreateFeatureExtractor("/nonexistent/dino_vits8.pth");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace transeg::features
