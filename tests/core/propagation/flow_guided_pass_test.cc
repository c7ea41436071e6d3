// File: tests/core/propagation/flow_guided_pass_test.cc
#include "core/propagation/flow_guided_pass.h"

#include <gtest/gtest.h>

#include "opencv2/imgproc.hpp"

namespace transeg::propagation {
namespace {

constexpr int kW = 64;
constexpr int kH = 32;

// A textured grey guide (so that the flow has something to track) whose
// left part is dark and right part bright, the edge at column `edge`.
cv::Mat EdgeGuide(int edge) {
  cv::Mat guide(kH, kW, CV_32F);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      const float texture = 0.05f * ((x * 7 + y * 13) % 5) / 4.0f;
      guide.at<float>(y, x) = (x >= edge ? 0.75f : 0.2f) + texture;
    }
  }
  return guide;
}

// One-hot [kH * kW, 2]: class 1 right of `edge`.
nn::RowMatrix EdgeLabels(int edge) {
  nn::RowMatrix out = nn::RowMatrix::Zero(kH * kW, 2);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) out(y * kW + x, x >= edge ? 1 : 0) = 1.0f;
  }
  return out;
}

// A vote on the 8 x 16 patch grid (patch 8, stride 2: fine = 4x) whose
// class-1 share ramps from 0 to 1 over patches 6..9: the coarse, blurred
// boundary the affinity vote gives.
nn::RowMatrix BlurredVote() {
  nn::RowMatrix vote(8 * 16, 2);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 16; ++x) {
      const float f = std::clamp((x - 6) / 3.0f, 0.0f, 1.0f);
      vote(y * 16 + x, 0) = 1.0f - f;
      vote(y * 16 + x, 1) = f;
    }
  }
  return vote;
}

int ClassOneColumns(const nn::RowMatrix& soft, int y) {
  int count = 0;
  for (int x = 0; x < kW; ++x) count += soft(y * kW + x, 1) > 0.5f;
  return count;
}

TEST(FlowGuidedPassTest, FineGridSize) {
  EXPECT_EQ(FineGridSize(60, 104, 8, 4), cv::Size(208, 120));
  EXPECT_EQ(FineGridSize(30, 52, 16, 4), cv::Size(208, 120));
  EXPECT_EQ(FineGridSize(3, 5, 8, 3), cv::Size(14, 8));
}

TEST(FlowGuidedPassTest, RefinementMovesTheVoteTowardsTheImageEdge) {
  // With no flow weight, S_t is the upsampled vote (its 0.5 crossing at
  // column 32 of 64), refined by the guide whose edge is at column 35: the
  // refined map steps at the edge (a jump of > 0.25 between columns 34 and
  // 35, where the vote ramps by 0.04 per column) and its crossing moves
  // towards the edge.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_weight = 0.0f;
  options.guide_radius = 3;
  options.guide_eps = 1e-3f;
  auto refined = FlowGuidedPass::Create(options, 2);
  options.guide_radius = 0;
  auto plain = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(refined.ok() && plain.ok());
  ASSERT_TRUE((*refined)->Start(EdgeGuide(35), EdgeLabels(35)).ok());
  ASSERT_TRUE((*plain)->Start(EdgeGuide(35), EdgeLabels(35)).ok());
  auto r = (*refined)->Step(EdgeGuide(35), BlurredVote(), 8, 16);
  auto p = (*plain)->Step(EdgeGuide(35), BlurredVote(), 8, 16);
  ASSERT_TRUE(r.ok() && p.ok()) << r.status() << p.status();
  const int y = kH / 2;
  EXPECT_NEAR(ClassOneColumns(*p, y), kW - 32, 1);
  EXPECT_GT((*r)(y * kW + 35, 1) - (*r)(y * kW + 34, 1), 0.25f);
  EXPECT_LT((*p)(y * kW + 35, 1) - (*p)(y * kW + 34, 1), 0.1f);
  EXPECT_LT(std::abs(ClassOneColumns(*r, y) - (kW - 35)),
            std::abs(ClassOneColumns(*p, y) - (kW - 35)));
  for (Eigen::Index i = 0; i < r->rows(); ++i) {
    ASSERT_NEAR(r->row(i).sum(), 1.0f, 1e-5f);
  }
}

TEST(FlowGuidedPassTest, FlowCarriesTheLabelsWithTheImage) {
  // Flow alone (weight 1, no refinement): the image moves 4 px right, and
  // the keyframe's labels move with it.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_weight = 1.0f;
  options.guide_radius = 0;
  auto pass = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(pass.ok());
  ASSERT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  auto out = (*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 16);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_NEAR(ClassOneColumns(*out, kH / 2), kW - 40, 1);
}

TEST(FlowGuidedPassTest, DecodeIsTheNormalisedArgmax) {
  // Channel 1 peaks at 0.4 and channel 0 never drops below 0.6: DINO's
  // per-channel min-max normalisation lets channel 1 win where it peaks.
  const cv::Size fine(4, 1);
  nn::RowMatrix soft(4, 2);
  soft << 1.0f, 0.0f, 0.9f, 0.1f, 0.6f, 0.4f, 0.6f, 0.4f;
  const cv::Mat labels = DecodeFineLabels(soft, fine, {3, 7}, cv::Size(8, 1));
  const std::vector<uint8_t> expected = {3, 3, 3, 3, 7, 7, 7, 7};
  for (int x = 0; x < 8; ++x) EXPECT_EQ(labels.at<uint8_t>(0, x), expected[x]);
}

TEST(FlowGuidedPassTest, Errors) {
  EXPECT_FALSE(FlowGuidedPass::Create({.stride = 0}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.flow_weight = 1.5f}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.guide_radius = -1}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.guide_eps = 0.0f}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({}, 0).ok());
  auto pass = FlowGuidedPass::Create({}, 2);
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ((*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 16).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE((*pass)->Start(EdgeGuide(40), EdgeLabels(40).leftCols(1)).ok());
  ASSERT_TRUE((*pass)->Start(EdgeGuide(40), EdgeLabels(40)).ok());
  EXPECT_FALSE((*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 15).ok());
}

}  // namespace
}  // namespace transeg::propagation
