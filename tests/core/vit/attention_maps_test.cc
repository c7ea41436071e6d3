// File: tests/core/vit/attention_maps_test.cc
//
// The maps `transeg attention` writes, on a real frame (RELLIS-3D,
// 1920x1200) with a DINO and a DINOv2-with-registers test model: the files
// exist at the frame's size and hold the CLS row of the attention that
// `transeg features --attention` writes.
#include "core/vit/attention_maps.h"

#include <numeric>

#include "absl/strings/str_cat.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::vit {
namespace {

TEST(KeepMassMaskTest, KeepsTheLargestValuesHoldingTheMass) {
  // Sorted: 0.05 0.1 0.15 0.3 0.4; cumulative 0.05 0.15 0.3 0.6 1.0 > 0.4.
  EXPECT_EQ(KeepMassMask({0.1f, 0.4f, 0.05f, 0.3f, 0.15f}, 0.6),
            (std::vector<uint8_t>{0, 1, 0, 1, 0}));
  // Unnormalised input: the same after the sum.
  EXPECT_EQ(KeepMassMask({1.f, 4.f, 0.5f, 3.f, 1.5f}, 0.6),
            (std::vector<uint8_t>{0, 1, 0, 1, 0}));
  EXPECT_EQ(KeepMassMask({1.f, 1.f}, 1.0), (std::vector<uint8_t>{1, 1}));
}

TEST(ClsAttentionTest, RefusesAMissingOrMisSizedAttention) {
  VitOutput out;
  out.grid_h = 2;
  out.grid_w = 2;
  EXPECT_EQ(ClsAttentionOf(out, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  out.attention = AttentionMaps{1, 5, std::vector<float>(25, 0.2f)};
  EXPECT_TRUE(ClsAttentionOf(out, 0).ok());
  EXPECT_EQ(ClsAttentionOf(out, 4).status().code(),
            absl::StatusCode::kInvalidArgument);
}

class AttentionCommandTest : public ::testing::TestWithParam<const char*> {};

TEST_P(AttentionCommandTest, RealFrameMapsEqualTheFeaturesAttention) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::filesystem::path frame =
      data / "rellis3d/00000/pylon_camera_node/frame000104-1581624663_149.jpg";
  const std::filesystem::path model =
      std::filesystem::path("tests/testdata/vit") / GetParam();
  transeg::testing::ScopedTempDir dir;
  AttentionMapsOptions options;
  // 16x28 (p = 14) or 28x49 (p = 8) patches: a small attention matrix.
  options.features.resize_height = 224;
  options.features.resize_width = 392;
  options.features.num_threads = 2;
  // As `transeg attention` and `transeg features --attention` run them
  // (client/commands/local_vit.h).
  auto vit = VitModel::Load(model, VitLoadOptions());
  ASSERT_TRUE(vit.ok()) << vit.status();
  auto image = io::ReadImageFile(frame);
  ASSERT_TRUE(image.ok()) << image.status();
  ASSERT_TRUE(
      WriteAttentionMaps(**vit, *image, options, dir.path() / "maps").ok());
  FeaturesOptions features = options.features;
  features.attention = true;
  ASSERT_TRUE(
      WriteFeatures(**vit, *image, features, dir.path() / "features").ok());

  auto attention = io::ReadNpy(dir.path() / "features" / "attention.npy");
  auto tokens = io::ReadNpy(dir.path() / "features" / "patch_tokens.npy");
  auto cls = io::ReadNpy(dir.path() / "maps" / "cls_attention.npy");
  ASSERT_TRUE(attention.ok() && tokens.ok() && cls.ok());
  const int64_t heads = attention->shape[0];
  const int64_t t = attention->shape[1];
  const int64_t n = tokens->shape[0];
  const int64_t first = t - n;  // 1 + registers
  ASSERT_EQ(cls->shape.size(), 3u);
  EXPECT_EQ(cls->shape[0], heads + 1);
  ASSERT_EQ(cls->shape[1] * cls->shape[2], n);
  const int64_t gw = cls->shape[2];
  // Each head's map is its CLS row over the patches, bit for bit; the last
  // map is their mean.
  for (int64_t h = 0; h < heads; ++h) {
    for (int64_t i = 0; i < n; ++i) {
      ASSERT_EQ(cls->values[h * n + i],
                attention->values[h * t * t + first + i])
          << "head " << h << " patch " << i;
    }
  }
  for (int64_t i = 0; i < n; ++i) {
    double mean = 0;
    for (int64_t h = 0; h < heads; ++h) {
      mean += attention->values[h * t * t + first + i];
    }
    EXPECT_NEAR(cls->values[heads * n + i], mean / heads, 1e-6);
  }

  auto bgr = io::ReadImageFile(frame);
  ASSERT_TRUE(bgr.ok());
  const int p = std::string(GetParam()).find("mini2") == 0 ? 14 : 8;
  // Frame pixel of the centre of patch (gy, gx): the input is 392x224.
  auto centre = [&](int64_t i) {
    return cv::Point(static_cast<int>(((i % gw) * p + p / 2) * 1920 / 392),
                     static_cast<int>(((i / gw) * p + p / 2) * 1200 / 224));
  };
  cv::Mat top_colour;
  cv::applyColorMap(cv::Mat(1, 1, CV_8UC1, cv::Scalar(255)), top_colour,
                    cv::COLORMAP_VIRIDIS);
  for (int64_t k = 0; k <= heads; ++k) {
    const std::string stem = k == heads ? "mean" : absl::StrCat("head", k);
    const cv::Mat heat =
        cv::imread((dir.path() / "maps" / (stem + ".png")).string());
    const cv::Mat mask =
        cv::imread((dir.path() / "maps" / (stem + "_mask.png")).string(),
                   cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(heat.empty() || mask.empty()) << stem;
    EXPECT_EQ(heat.size(), cv::Size(1920, 1200)) << stem;
    EXPECT_EQ(mask.size(), cv::Size(1920, 1200)) << stem;
    EXPECT_EQ(mask.type(), CV_8UC1);
    const std::vector<float> map(cls->values.begin() + k * n,
                                 cls->values.begin() + (k + 1) * n);
    const std::vector<uint8_t> keep = KeepMassMask(map, 0.6);
    double kept = 0, total = 0;
    for (int64_t i = 0; i < n; ++i) {
      EXPECT_EQ(mask.at<uint8_t>(centre(i)), keep[i] ? 255 : 0)
          << stem << " patch " << i;
      total += map[i];
      if (keep[i]) kept += map[i];
    }
    EXPECT_GE(kept / total, 0.6 - 1e-6) << stem;
    // The hottest patch is viridis' top colour, half over the frame.
    const int64_t hottest =
        std::max_element(map.begin(), map.end()) - map.begin();
    const cv::Vec3b got = heat.at<cv::Vec3b>(centre(hottest));
    const cv::Vec3b under = bgr->at<cv::Vec3b>(centre(hottest));
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(got[c], 0.5 * under[c] + 0.5 * top_colour.at<cv::Vec3b>(0)[c],
                  1.0)
          << stem;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(DinoAndDinov2, AttentionCommandTest,
                         ::testing::Values("mini_state_dict.pth",
                                           "mini2_reg_hf.safetensors"),
                         [](const auto& info) {
                           return std::string(info.param).find("mini2") == 0
                                      ? std::string("dinov2_registers")
                                      : std::string("dino");
                         });

}  // namespace
}  // namespace transeg::vit
