// File: tests/core/propagation/pytorch_golden_test.cc
//
// The streaming propagator against DINO's own code run by PyTorch
// (tests/testdata/propagation/make_golden.py: eval_video_segmentation.py's
// label_propagation, queue loop, bilinear upsample, norm_mask, argmax and
// PIL-nearest resize, on seeded features of an 8-frame 12 x 16 sequence,
// n_last_frames 3, neighborhood 4, top-5).
#include <filesystem>

#include "core/io/npy.h"
#include "core/propagation/label_propagator.h"
#include "gtest/gtest.h"

namespace transeg::propagation {
namespace {

constexpr int kFrames = 8, kH = 12, kW = 16, kDim = 16, kClasses = 3;
constexpr int kOriH = 100, kOriW = 130;

std::filesystem::path Golden(const std::string& name) {
  return std::filesystem::path("tests/testdata/propagation") / name;
}

TEST(PytorchGoldenTest, SameSoftLabelsAndLabelMapsAsDino) {
  auto features = io::ReadNpy(Golden("golden_features.npy"));
  auto seg = io::ReadNpy(Golden("golden_seg.npy"));
  auto soft = io::ReadNpy(Golden("golden_soft.npy"));
  auto labels = io::ReadNpy(Golden("golden_labels.npy"));
  ASSERT_TRUE(features.ok()) << features.status();
  ASSERT_TRUE(seg.ok() && soft.ok() && labels.ok());
  ASSERT_EQ(features->shape, (std::vector<int64_t>{kFrames, kH * kW, kDim}));
  ASSERT_EQ(soft->shape, (std::vector<int64_t>{kFrames - 1, kClasses, kH, kW}));
  ASSERT_EQ(labels->shape, (std::vector<int64_t>{kFrames - 1, kOriH, kOriW}));

  auto map_of = [&](int t) {
    features::FeatureMap map;
    map.grid_h = kH;
    map.grid_w = kW;
    map.patch_size = 8;
    map.patches = Eigen::Map<const nn::RowMatrix>(
        features->values.data() + static_cast<size_t>(t) * kH * kW * kDim,
        kH * kW, kDim);
    return map;
  };
  cv::Mat key(kH, kW, CV_8UC1);
  for (int i = 0; i < kH * kW; ++i) {
    key.at<uint8_t>(i / kW, i % kW) = static_cast<uint8_t>(seg->values[i]);
  }
  PropagationOptions options;
  options.n_last_frames = 3;
  options.neighborhood = 4;
  auto prop = LabelPropagator::Create(options, {0, 1, 2});
  ASSERT_TRUE(prop.ok());
  // The keyframe labels are already on the grid: the nearest resize to the
  // grid is the identity.
  ASSERT_TRUE((*prop)->SetKeyframe(map_of(0), key).ok());
  int total_differ = 0;
  for (int t = 1; t < kFrames; ++t) {
    auto out = (*prop)->Push(map_of(t), cv::Size(kOriW, kOriH));
    ASSERT_TRUE(out.ok()) << out.status();
    float max_diff = 0.0f;
    for (int c = 0; c < kClasses; ++c) {
      for (int i = 0; i < kH * kW; ++i) {
        const float expected =
            soft->values[((static_cast<size_t>(t - 1) * kClasses + c) * kH *
                          kW) +
                         i];
        max_diff = std::max(max_diff, std::abs(out->soft(i, c) - expected));
      }
    }
    EXPECT_LT(max_diff, 1e-5f) << "frame " << t;
    int differ = 0;
    for (int y = 0; y < kOriH; ++y) {
      for (int x = 0; x < kOriW; ++x) {
        const int expected = static_cast<int>(
            labels
                ->values[(static_cast<size_t>(t - 1) * kOriH + y) * kOriW + x]);
        differ += out->labels.at<uint8_t>(y, x) != expected;
      }
    }
    EXPECT_LE(differ, kOriH * kOriW / 200) << "frame " << t;  // >= 99.5%
    total_differ += differ;
  }
  // Measured: 1 pixel of 91,000 differs (a near-tie of two channels after
  // float rounding); allow a few, not a systematic deviation.
  EXPECT_LE(total_differ, 10);
}

}  // namespace
}  // namespace transeg::propagation
