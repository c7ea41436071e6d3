// File: tests/core/selection/descriptors_test.cc
#include "core/selection/descriptors.h"

#include <cmath>
#include <random>

#include "core/data/synthetic.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace transeg::selection {
namespace {

using ::testing::HasSubstr;

// A FeatureExtractor whose patch k of an image holds (k, 10k + mean pixel)
// on a 4 x 6 grid, so pooled values are known in closed form.
class FakeExtractor : public features::FeatureExtractor {
 public:
  std::string name() const override { return "fake"; }
  int patch_size() const override { return 8; }
  int dim() const override { return 2; }
  absl::StatusOr<features::FeatureMap> Extract(
      const cv::Mat& bgr) const override {
    if (bgr.empty()) return absl::InvalidArgumentError("empty image");
    features::FeatureMap m;
    m.grid_h = 4;
    m.grid_w = 6;
    m.patch_size = 8;
    m.patches.resize(24, 2);
    const float mean = static_cast<float>(cv::mean(bgr)[0]);
    for (int k = 0; k < 24; ++k) {
      m.patches(k, 0) = static_cast<float>(k);
      m.patches(k, 1) = 10.0f * static_cast<float>(k) + mean;
    }
    m.global = nn::Vector::Constant(3, mean);
    return m;
  }
};

TEST(DescriptorsTest, PooledPatchesAreChannelMajorAdaptiveAverages) {
  FakeExtractor fake;
  auto d = CreateFrameDescriber({DescriptorKind::kPooledPatches, 2, 3}, nullptr,
                                &fake);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ((*d)->cells_per_channel(), 6);
  cv::Mat img(32, 48, CV_8UC3, cv::Scalar(4, 4, 4));
  auto phi = (*d)->Describe(img);
  ASSERT_TRUE(phi.ok()) << phi.status();
  ASSERT_EQ(phi->size(), 12);
  // Cell (0, 0) pools patches (0..1, 0..1): k = 0, 1, 6, 7 -> mean 3.5.
  EXPECT_FLOAT_EQ((*phi)(0), 3.5f);
  // Channel 1, same cell: 10 * 3.5 + 4.
  EXPECT_FLOAT_EQ((*phi)(6), 39.0f);
  // Cell (1, 2) pools k = 16, 17, 22, 23 -> 19.5.
  EXPECT_FLOAT_EQ((*phi)(5), 19.5f);
}

TEST(DescriptorsTest, GlobalIsTheExtractorsGlobalVector) {
  FakeExtractor fake;
  auto d = CreateFrameDescriber({DescriptorKind::kGlobal}, nullptr, &fake);
  ASSERT_TRUE(d.ok());
  std::vector<cv::Mat> frames = {cv::Mat(16, 16, CV_8UC3, cv::Scalar::all(1)),
                                 cv::Mat(16, 16, CV_8UC3, cv::Scalar::all(9))};
  auto phi = DescribeFrames(**d, frames, 2);
  ASSERT_TRUE(phi.ok());
  EXPECT_EQ(phi->rows(), 2);
  EXPECT_FLOAT_EQ((*phi)(1, 2), 9.0f);
  frames.push_back(cv::Mat());
  EXPECT_THAT(DescribeFrames(**d, frames, 1).status().message(),
              HasSubstr("frame 2"));
}

TEST(DescriptorsTest, DepthFeaturesOnTheFixtureNetwork) {
  auto net = sde::DepthNetwork::Load("tests/testdata/sde/tiny_monodepth.json");
  ASSERT_TRUE(net.ok()) << net.status();
  auto d = CreateFrameDescriber({}, net->get(), nullptr);
  ASSERT_TRUE(d.ok());
  auto seq = data::SyntheticSequence::Create(
      {.num_frames = 3, .width = 160, .height = 96});
  ASSERT_TRUE(seq.ok());
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 3; ++i) frames.push_back(seq->Frame(i)->image);
  auto phi = DescribeFrames(**d, frames, 1);
  ASSERT_TRUE(phi.ok()) << phi.status();
  // 16 decoder channels at stride 8 (8 x 16), pooled to 4 x 8.
  EXPECT_EQ(phi->cols(), 16 * 32);
  auto one = (*net)->Run(frames[1]);
  ASSERT_TRUE(one.ok());
  auto pooled = sde::PoolFeatures(*one, 4, 8);
  ASSERT_TRUE(pooled.ok());
  EXPECT_FLOAT_EQ((*phi)(1, 37), (*pooled)[37]);
  EXPECT_EQ(CreateFrameDescriber({}, nullptr, nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(DescriptorsTest, StandardisePerChannelMatchesTorchStd) {
  std::mt19937 rng(2);
  std::normal_distribution<float> g(3.0f, 2.0f);
  nn::RowMatrix x(5, 6);  // 3 channels x 2 cells.
  for (int i = 0; i < 30; ++i) x.data()[i] = g(rng);
  x.col(4).setConstant(7.0f);
  x.col(5).setConstant(7.0f);  // Channel 2 is constant.
  nn::RowMatrix y = x;
  ASSERT_TRUE(StandardisePerChannel(2, &y).ok());
  for (int c = 0; c < 2; ++c) {
    const auto block = x.middleCols(2 * c, 2).cast<double>();
    const double mean = block.mean();
    const double sd =
        std::sqrt((block.array() - mean).square().sum() / (10 - 1));
    for (int i = 0; i < 5; ++i) {
      for (int k = 0; k < 2; ++k) {
        EXPECT_NEAR(y(i, 2 * c + k), (x(i, 2 * c + k) - mean) / sd, 1e-5);
      }
    }
  }
  EXPECT_EQ(y.col(4).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(StandardisePerChannel(4, &y).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(DescriptorsTest, ParseKinds) {
  EXPECT_EQ(*ParseDescriptorKind("cls"), DescriptorKind::kGlobal);
  EXPECT_EQ(*ParseDescriptorKind("patches"), DescriptorKind::kPooledPatches);
  EXPECT_EQ(*ParseDescriptorKind("depth"), DescriptorKind::kDepthFeatures);
  EXPECT_THAT(ParseDescriptorKind("sift").status().message(),
              HasSubstr("expected depth"));
}

}  // namespace
}  // namespace transeg::selection
