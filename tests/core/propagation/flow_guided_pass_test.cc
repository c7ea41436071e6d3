// File: tests/core/propagation/flow_guided_pass_test.cc
#include "core/propagation/flow_guided_pass.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "opencv2/imgproc.hpp"
#include "opencv2/video/tracking.hpp"

namespace transeg::propagation {
namespace {

constexpr int kW = 64;
constexpr int kH = 32;

// A textured grey guide (so that the flow has something to track) of
// `scale` times kW x kH whose left part is dark and right part bright, the
// edge at column edge * scale.
cv::Mat ScaledEdgeGuide(int edge, int scale) {
  cv::Mat guide(kH * scale, kW * scale, CV_32F);
  for (int y = 0; y < guide.rows; ++y) {
    for (int x = 0; x < guide.cols; ++x) {
      const float texture = 0.05f * ((x * 7 + y * 13) % 5) / 4.0f;
      guide.at<float>(y, x) = (x >= edge * scale ? 0.75f : 0.2f) + texture;
    }
  }
  return guide;
}

cv::Mat EdgeGuide(int edge) { return ScaledEdgeGuide(edge, 1); }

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
  options.flow_scale = 1;  // guides on the fine grid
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
  options.flow_scale = 1;  // guides on the fine grid
  options.flow_weight = 1.0f;
  options.guide_radius = 0;
  auto pass = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(pass.ok());
  ASSERT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  auto out = (*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 16);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_NEAR(ClassOneColumns(*out, kH / 2), kW - 40, 1);
}

TEST(FlowGuidedPassTest, ConsistencyWeightFollowsTheFlowBack) {
  // u = +2 cells in x everywhere; u' = -2 from column 7 on and 0 left of it.
  // At column 5, x + u = 7: u' undoes u, the weight is a. At column 2,
  // x + u = 4: u' = 0, e = 2, the weight is a exp(-4 / (2 sigma^2)).
  const cv::Mat flow(8, 16, CV_32FC2, cv::Scalar(2.0f, 0.0f));
  cv::Mat back(8, 16, CV_32FC2, cv::Scalar(0.0f, 0.0f));
  back.colRange(7, 16).setTo(cv::Scalar(-2.0f, 0.0f));
  const cv::Mat w = FlowConsistencyWeight(flow, back, 0.5f, 1.0f);
  ASSERT_EQ(w.type(), CV_32FC1);
  EXPECT_NEAR(w.at<float>(4, 5), 0.5f, 1e-6f);
  EXPECT_NEAR(w.at<float>(4, 2), 0.5f * std::exp(-2.0f), 1e-6f);
  EXPECT_NEAR(FlowConsistencyWeight(flow, back, 0.5f, 2.0f).at<float>(4, 2),
              0.5f * std::exp(-0.5f), 1e-6f);
}

TEST(FlowGuidedPassTest, ConfidenceFusionFavoursTheMoreDecidedMap) {
  // Three cells, w = 0.5: the warped map decided and the vote split (2/3 to
  // the flow), the reverse (1/3), and both empty (w).
  const cv::Mat weight(1, 3, CV_32F, cv::Scalar(0.5f));
  std::vector<cv::Mat> voted = {(cv::Mat_<float>(1, 3) << 0.5f, 1.0f, 0.0f),
                                (cv::Mat_<float>(1, 3) << 0.5f, 0.0f, 0.0f)};
  std::vector<cv::Mat> warped = {(cv::Mat_<float>(1, 3) << 1.0f, 0.5f, 0.0f),
                                 (cv::Mat_<float>(1, 3) << 0.0f, 0.5f, 0.0f)};
  const cv::Mat out = ConfidenceFusionWeight(weight, voted, warped);
  EXPECT_NEAR(out.at<float>(0, 0), 2.0f / 3.0f, 1e-6f);
  EXPECT_NEAR(out.at<float>(0, 1), 1.0f / 3.0f, 1e-6f);
  EXPECT_NEAR(out.at<float>(0, 2), 0.5f, 1e-6f);
}

// S_t of one Step over a still image (the guide repeated, so the flow is 0
// both ways) from the keyframe EdgeLabels(36) with an undecided vote (0.5
// for both classes everywhere).
nn::RowMatrix StillStep(const FlowGuidedOptions& options) {
  auto pass = FlowGuidedPass::Create(options, 2);
  EXPECT_TRUE(pass.ok());
  EXPECT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  const nn::RowMatrix vote = nn::RowMatrix::Constant(8 * 16, 2, 0.5f);
  auto out = (*pass)->Step(EdgeGuide(36), vote, 8, 16);
  EXPECT_TRUE(out.ok()) << out.status();
  return out.ok() ? *out : nn::RowMatrix();
}

TEST(FlowGuidedPassTest, ConsistentFlowKeepsTheFixedWeight) {
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  const nn::RowMatrix fixed = StillStep(options);
  options.consistency_sigma = 1.0f;
  const nn::RowMatrix checked = StillStep(options);
  ASSERT_EQ(fixed.rows(), kH * kW);
  ASSERT_EQ(checked.rows(), kH * kW);
  // a = 0.5: the keyframe's class gets 0.5 * 1 + 0.5 * 0.5 = 0.75.
  const int y = kH / 2;
  EXPECT_NEAR(fixed(y * kW + 50, 1), 0.75f, 1e-3f);
  EXPECT_LT((fixed - checked).cwiseAbs().maxCoeff(), 1e-3f);
}

TEST(FlowGuidedPassTest, ConfidenceFusionLeansOnTheDecidedPrior) {
  // The warped keyframe is decided (cW = 1), the vote is not (cV = 0.5): the
  // flow weight 0.5 becomes 2/3 and the keyframe's class gets
  // 2/3 + 1/3 * 0.5 = 5/6 instead of 0.75, on both sides of the edge.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  options.confidence_fusion = true;
  const nn::RowMatrix out = StillStep(options);
  ASSERT_EQ(out.rows(), kH * kW);
  const int y = kH / 2;
  EXPECT_NEAR(out(y * kW + 50, 1), 5.0f / 6.0f, 1e-3f);
  EXPECT_NEAR(out(y * kW + 10, 0), 5.0f / 6.0f, 1e-3f);
}

// The keyframe's context entry on the 8 x 16 patch grid (patch 8, stride
// 2): features (px, py) name each patch, labels class 1 from patch `edge`.
ContextFrame NamedKeyframe(int edge) {
  ContextFrame key;
  key.features.resize(8 * 16, 2);
  key.soft = nn::RowMatrix::Zero(8 * 16, 2);
  for (int y = 0; y < 8; ++y) {
    for (int x = 0; x < 16; ++x) {
      key.features.row(y * 16 + x) << x, y;
      key.soft(y * 16 + x, x >= edge ? 1 : 0) = 1.0f;
    }
  }
  return key;
}

TEST(FlowGuidedPassTest, TrackedKeyframeFollowsTheImage) {
  // The image moves one patch (4 fine cells) right: the tracked keyframe's
  // class-1 patches start one patch later, and every tracked patch carries
  // the features and labels of one same keyframe patch.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  options.track_keyframe = true;
  auto pass = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(pass.ok());
  ASSERT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  const ContextFrame key = NamedKeyframe(9);
  ASSERT_TRUE((*pass)->StartTracking(key, 8, 16, 8).ok());
  auto tracked = (*pass)->Track(EdgeGuide(40));
  ASSERT_TRUE(tracked.ok()) << tracked.status();
  ASSERT_NE(*tracked, nullptr);
  const ContextFrame& t = **tracked;
  int class_one = 0;
  for (int x = 0; x < 16; ++x) class_one += t.soft(4 * 16 + x, 1) > 0.5f;
  EXPECT_EQ(class_one, 16 - 10);
  for (Eigen::Index i = 0; i < t.features.rows(); ++i) {
    const int src = static_cast<int>(t.features(i, 1)) * 16 +
                    static_cast<int>(t.features(i, 0));
    ASSERT_EQ(t.soft.row(i), key.soft.row(src)) << i;
  }
}

TEST(FlowGuidedPassTest, StepAfterTrackEqualsStepAlone) {
  // Track computes the flow Step then reuses: the fused map is the same.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  auto plain = FlowGuidedPass::Create(options, 2);
  options.track_keyframe = true;
  auto tracking = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(plain.ok() && tracking.ok());
  ASSERT_TRUE((*plain)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  ASSERT_TRUE((*tracking)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  ASSERT_TRUE((*tracking)->StartTracking(NamedKeyframe(9), 8, 16, 8).ok());
  auto none = (*plain)->Track(EdgeGuide(40));
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, nullptr);
  const cv::Mat next = EdgeGuide(40);
  ASSERT_TRUE((*tracking)->Track(next).ok());
  auto a = (*tracking)->Step(next, BlurredVote(), 8, 16);
  auto b = (*plain)->Step(next, BlurredVote(), 8, 16);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ((*a - *b).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(FlowGuidedPassTest, TrackingErrors) {
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  options.track_keyframe = true;
  auto pass = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ((*pass)->StartTracking(NamedKeyframe(9), 8, 16, 8).code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  EXPECT_EQ((*pass)->Track(EdgeGuide(40)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  // A 16 px patch grid does not give the 64 x 32 fine grid.
  EXPECT_EQ((*pass)->StartTracking(NamedKeyframe(9), 8, 16, 16).code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE((*pass)->StartTracking(NamedKeyframe(9), 8, 16, 8).ok());
  EXPECT_EQ((*pass)->Track(cv::Mat(8, 8, CV_32F, 0.5f)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Two Steps (guides EdgeGuide(40), then EdgeGuide(44)) from EdgeLabels(36)
// after `history` earlier passes over other frames on the same object.
nn::RowMatrix SecondStepAfter(const FlowGuidedOptions& options, int history) {
  auto pass = FlowGuidedPass::Create(options, 2);
  EXPECT_TRUE(pass.ok());
  for (int h = 0; h < history; ++h) {
    EXPECT_TRUE((*pass)->Start(EdgeGuide(20), EdgeLabels(20)).ok());
    EXPECT_TRUE((*pass)->Step(EdgeGuide(26), BlurredVote(), 8, 16).ok());
  }
  EXPECT_TRUE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  EXPECT_TRUE((*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 16).ok());
  auto out = (*pass)->Step(EdgeGuide(44), BlurredVote(), 8, 16);
  EXPECT_TRUE(out.ok());
  return out.ok() ? *out : nn::RowMatrix();
}

TEST(FlowGuidedPassTest, StartForgetsTheFlowWithOrWithoutWarmStart) {
  // A pass's result does not depend on the passes before it: without warm
  // start each flow starts from zero, with it Start drops the last flow.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  for (bool warm : {false, true}) {
    options.warm_start_flow = warm;
    const nn::RowMatrix fresh = SecondStepAfter(options, 0);
    const nn::RowMatrix used = SecondStepAfter(options, 2);
    ASSERT_EQ(fresh.rows(), kH * kW);
    EXPECT_EQ((fresh - used).cwiseAbs().maxCoeff(), 0.0f) << warm;
  }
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

TEST(FlowGuidedPassTest, DecodeUpsamplesBilinearlyBeforeTheArgmax) {
  // Three cells to 12 pixels: channel 0 is 1, 1, 0 and channel 1 0, 0.6, 1
  // (both already min-max normalised). Pixel x samples cell (x + 0.5) / 4 -
  // 0.5; the scores cross between cells 1 and 2 at 1.29, so pixel 7 (cell
  // 1.375: 0.625 against 0.75) is channel 1's, where the nearest cell would
  // have given it channel 0.
  const cv::Size fine(3, 1);
  nn::RowMatrix soft(3, 2);
  soft << 1.0f, 0.0f, 1.0f, 0.6f, 0.0f, 1.0f;
  const cv::Mat labels = DecodeFineLabels(soft, fine, {3, 7}, cv::Size(12, 2));
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 12; ++x) {
      EXPECT_EQ(labels.at<uint8_t>(y, x), x < 7 ? 3 : 7) << "pixel " << x;
    }
  }
}

TEST(FlowGuidedPassTest, FusedContextIsOneHotWhereDecided) {
  // 2 x 3 patches of 8 px on a 4 px fine grid (2 x 2 cells per patch), 2
  // classes. Patch 0: all cells 0.9 class 1 -> one-hot class 1. Patch 1:
  // cells 0.7 / 0.8 / 0.8 / 0.7 class 0 (mean 0.75, the share itself) ->
  // one-hot class 0. Patch 2: 0.6 class 1 (below the share) -> DINO's row.
  // Patches 3-5: ties (0.5 / 0.5, below) -> DINO's rows.
  const cv::Size fine(6, 4);
  nn::RowMatrix fine_soft = nn::RowMatrix::Constant(fine.area(), 2, 0.5f);
  auto set = [&](int px, int py, std::vector<float> class0) {
    for (int i = 0; i < 4; ++i) {
      const int cell = (2 * py + i / 2) * fine.width + 2 * px + i % 2;
      fine_soft(cell, 0) = class0[i];
      fine_soft(cell, 1) = 1.0f - class0[i];
    }
  };
  set(0, 0, {0.1f, 0.1f, 0.1f, 0.1f});
  set(1, 0, {0.7f, 0.8f, 0.8f, 0.7f});
  set(2, 0, {0.4f, 0.4f, 0.4f, 0.4f});
  nn::RowMatrix dino(6, 2);
  dino << 0.2f, 0.3f, 0.9f, 0.05f, 0.1f, 0.4f, 0.3f, 0.3f, 0.5f, 0.2f, 0.0f,
      0.6f;
  auto out = FusedContextLabels(fine_soft, fine, dino, 2, 3, 8, 4, 0.75f);
  ASSERT_TRUE(out.ok()) << out.status();
  nn::RowMatrix expected = dino;
  expected.row(0) << 0.0f, 1.0f;
  expected.row(1) << 1.0f, 0.0f;
  EXPECT_EQ((*out - expected).cwiseAbs().maxCoeff(), 0.0f) << *out;
  // Patch 14 on a 4 px grid: cells straddle patches; cell x belongs to
  // floor((x + 0.5) * 4 / 14). 1 x 2 patches -> ceil(28 / 4) = 7 cells:
  // cells 0-2 to patch 0, 3-6 (3.5 * 4 / 14 = 1) to patch 1.
  const cv::Size fine14(7, 4);
  nn::RowMatrix soft14(fine14.area(), 2);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 7; ++x) {
      soft14.row(y * 7 + x) << (x < 3 ? 1.0f : 0.0f), (x < 3 ? 0.0f : 1.0f);
    }
  }
  nn::RowMatrix dino14 = nn::RowMatrix::Constant(2, 2, 0.5f);
  auto out14 = FusedContextLabels(soft14, fine14, dino14, 1, 2, 14, 4, 1.0f);
  ASSERT_TRUE(out14.ok()) << out14.status();
  nn::RowMatrix expected14(2, 2);
  expected14 << 1.0f, 0.0f, 0.0f, 1.0f;
  EXPECT_EQ((*out14 - expected14).cwiseAbs().maxCoeff(), 0.0f) << *out14;
  EXPECT_FALSE(
      FusedContextLabels(fine_soft, fine, dino, 2, 2, 8, 4, 0.75f).ok());
  EXPECT_FALSE(
      FusedContextLabels(fine_soft, cv::Size(5, 4), dino, 2, 3, 8, 4, 0.75f)
          .ok());
  EXPECT_FALSE(
      FusedContextLabels(fine_soft, fine, dino, 2, 3, 8, 4, 0.0f).ok());
}

// A 2 x 3 patch grid of 8 px at stride 4 (fine grid 6 x 4 cells) whose
// flow is (2, -1) cells everywhere (the camera) but on patch 0's cells,
// where it is (2 + dx, -1).
cv::Mat CameraAndObjectFlow(float dx) {
  cv::Mat flow(4, 6, CV_32FC2, cv::Scalar(2.0f, -1.0f));
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 2; ++x) flow.at<cv::Point2f>(y, x).x += dx;
  }
  return flow;
}

TEST(FlowGuidedPassTest, MotionChannelsAreTheMotionAgainstTheFrames) {
  nn::RowMatrix patches(6, 3);
  patches << 3, 4, 0, 0, 0, 2, 1, 1, 1, 0, 0, 0, 5, 0, 0, 0, 1, 0;
  // Patch 0 moves 3 cells against the median (the camera's (2, -1)); the
  // residual's rms over the 6 patches is sqrt(9 / 6) > 1 cell.
  auto moving =
      WithMotionChannels(patches, 2, 3, 8, 4, CameraAndObjectFlow(3.0f), 0.1f);
  ASSERT_TRUE(moving.ok()) << moving.status();
  ASSERT_EQ(moving->cols(), 5);
  EXPECT_NEAR((*moving)(0, 0), 0.6f, 1e-6f);  // appearance L2-normalised
  EXPECT_NEAR((*moving)(0, 1), 0.8f, 1e-6f);
  EXPECT_NEAR((*moving)(1, 2), 1.0f, 1e-6f);
  EXPECT_EQ(moving->row(3).head(3).norm(), 0.0f);  // a zero row stays zero
  EXPECT_NEAR((*moving)(0, 3), 0.1f * 3.0f / std::sqrt(9.0f / 6.0f), 1e-6f);
  EXPECT_NEAR((*moving)(0, 4), 0.0f, 1e-6f);
  for (int p = 1; p < 6; ++p) {
    EXPECT_NEAR((*moving)(p, 3), 0.0f, 1e-6f) << p;
    EXPECT_NEAR((*moving)(p, 4), 0.0f, 1e-6f) << p;
  }
  // Below one cell of rms the motion is not blown up: 0.6 cells stay 0.6.
  auto slow =
      WithMotionChannels(patches, 2, 3, 8, 4, CameraAndObjectFlow(0.6f), 0.1f);
  ASSERT_TRUE(slow.ok()) << slow.status();
  EXPECT_NEAR((*slow)(0, 3), 0.1f * 0.6f, 1e-6f);
  // Weight 0: the channels are there, and zero.
  auto off =
      WithMotionChannels(patches, 2, 3, 8, 4, CameraAndObjectFlow(3.0f), 0.0f);
  ASSERT_TRUE(off.ok());
  EXPECT_EQ(off->rightCols(2).cwiseAbs().maxCoeff(), 0.0f);

  EXPECT_FALSE(
      WithMotionChannels(patches, 2, 3, 8, 2, CameraAndObjectFlow(3.0f), 0.1f)
          .ok());  // the flow is not the fine grid at stride 2
  EXPECT_FALSE(WithMotionChannels(patches.topRows(5), 2, 3, 8, 4,
                                  CameraAndObjectFlow(3.0f), 0.1f)
                   .ok());
  EXPECT_FALSE(
      WithMotionChannels(patches, 2, 3, 8, 4, CameraAndObjectFlow(3.0f), -0.1f)
          .ok());
}

TEST(FlowGuidedPassTest, StepAfterFlowToPreviousEqualsStepAlone) {
  // FlowToPrevious computes the flow that Step then reuses.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 1;  // guides on the fine grid
  auto first = FlowGuidedPass::Create(options, 2);
  auto second = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_TRUE((*first)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  ASSERT_TRUE((*second)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
  const cv::Mat next = EdgeGuide(40);
  auto flow = (*first)->FlowToPrevious(next);
  ASSERT_TRUE(flow.ok()) << flow.status();
  ASSERT_EQ(flow->size(), (*first)->fine_size());
  // The edge moved 4 px right: the flow points back by about 4.
  EXPECT_NEAR(flow->at<cv::Point2f>(16, 39).x, -4.0f, 1.0f);
  auto a = (*first)->Step(next, BlurredVote(), 8, 16);
  auto b = (*second)->Step(next, BlurredVote(), 8, 16);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ((*a - *b).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(
      (*first)->FlowToPrevious(EdgeGuide(40).colRange(0, 10)).status().code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(FlowGuidedPassTest, FlowAtTheGuidesResolutionIsAveragedToTheFineGrid) {
  // flow_scale 4: the guides are 4x the fine grid each way; the flow is
  // DIS's on them, area-averaged to the fine grid and counted in cells.
  FlowGuidedOptions options;
  options.stride = 2;
  options.flow_scale = 4;
  options.flow_weight = 1.0f;  // the warp alone, as FlowCarriesTheLabels...
  auto pass = FlowGuidedPass::Create(options, 2);
  ASSERT_TRUE(pass.ok());
  ASSERT_TRUE((*pass)->Start(ScaledEdgeGuide(36, 4), EdgeLabels(36)).ok());
  EXPECT_EQ((*pass)->fine_size(), cv::Size(kW, kH));
  const cv::Mat next = ScaledEdgeGuide(40, 4);
  auto flow = (*pass)->FlowToPrevious(next);
  ASSERT_TRUE(flow.ok()) << flow.status();
  ASSERT_EQ(flow->size(), cv::Size(kW, kH));
  // The edge moved 16 px of the guide right, 4 cells: the flow points back
  // by about 4 cells.
  EXPECT_NEAR(flow->at<cv::Point2f>(16, 39).x, -4.0f, 1.0f);
  // Exactly DIS's flow on the 8-bit guides with the options' finest scale
  // and refinement iterations, area-averaged and divided by 4.
  cv::Mat current_u8, previous_u8;
  next.convertTo(current_u8, CV_8U, 255.0);
  ScaledEdgeGuide(36, 4).convertTo(previous_u8, CV_8U, 255.0);
  auto by_hand = [&](int refinement_iterations) {
    auto dis =
        cv::DISOpticalFlow::create(static_cast<int>(options.flow_preset));
    dis->setFinestScale(options.flow_finest_scale);
    dis->setVariationalRefinementIterations(refinement_iterations);
    cv::Mat dis_flow, expected;
    dis->calc(current_u8, previous_u8, dis_flow);
    cv::resize(dis_flow, expected, cv::Size(kW, kH), 0, 0, cv::INTER_AREA);
    return cv::Mat(expected * 0.25);
  };
  EXPECT_EQ(cv::norm(*flow, by_hand(options.flow_refinement_iterations),
                     cv::NORM_INF),
            0.0);
  // The preset's own refinement (5 iterations for MEDIUM) gives another
  // flow, and a pass asked for it computes that one.
  FlowGuidedOptions refined = options;
  refined.flow_refinement_iterations = 5;
  auto refined_pass = FlowGuidedPass::Create(refined, 2);
  ASSERT_TRUE(refined_pass.ok());
  ASSERT_TRUE(
      (*refined_pass)->Start(ScaledEdgeGuide(36, 4), EdgeLabels(36)).ok());
  auto refined_flow = (*refined_pass)->FlowToPrevious(next);
  ASSERT_TRUE(refined_flow.ok()) << refined_flow.status();
  EXPECT_EQ(cv::norm(*refined_flow, by_hand(5), cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(*refined_flow, *flow, cv::NORM_INF), 0.0);
  auto step = (*pass)->Step(next, BlurredVote(), 8, 16);
  ASSERT_TRUE(step.ok()) << step.status();
  EXPECT_EQ(step->rows(), kH * kW);
  // The labels moved with the edge.
  EXPECT_NEAR(ClassOneColumns(*step, kH / 2), kW - 40, 1);
  // A guide that is no multiple of the scale, or labels of the guide's own
  // size instead of the fine grid's, are refused.
  const absl::Status odd =
      (*pass)->Start(ScaledEdgeGuide(36, 4).colRange(0, 254), EdgeLabels(36));
  EXPECT_EQ(odd.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(odd.message().find("254x128"), absl::string_view::npos) << odd;
  EXPECT_FALSE((*pass)->Start(EdgeGuide(36), EdgeLabels(36)).ok());
}

TEST(FlowGuidedPassTest, Errors) {
  EXPECT_FALSE(FlowGuidedPass::Create({.stride = 0}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.flow_weight = 1.5f}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.guide_radius = -1}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.guide_eps = 0.0f}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({.consistency_sigma = -1.0f}, 2).ok());
  const absl::Status share =
      FlowGuidedPass::Create({.fused_context_share = 1.5f}, 2).status();
  EXPECT_EQ(share.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(share.message().find("fused context share"),
            absl::string_view::npos)
      << share;
  EXPECT_TRUE(FlowGuidedPass::Create({.fused_context_share = 0.0f}, 2).ok());
  EXPECT_EQ(
      FlowGuidedPass::Create({.flow_finest_scale = -1}, 2).status().message(),
      "flow finest scale -1 must be >= 0");
  EXPECT_TRUE(FlowGuidedPass::Create({.flow_finest_scale = 1}, 2).ok());
  EXPECT_EQ(FlowGuidedPass::Create({.flow_refinement_iterations = -1}, 2)
                .status()
                .message(),
            "flow refinement iterations -1 must be >= 0");
  EXPECT_TRUE(
      FlowGuidedPass::Create({.flow_refinement_iterations = 5}, 2).ok());
  EXPECT_EQ(
      FlowGuidedPass::Create({.motion_weight = -1.0f}, 2).status().message(),
      "motion weight -1 must be >= 0");
  EXPECT_TRUE(FlowGuidedPass::Create({.motion_weight = 0.0f}, 2).ok());
  EXPECT_FALSE(FlowGuidedPass::Create({}, 0).ok());
  EXPECT_EQ(FlowGuidedPass::Create({.flow_scale = 0}, 2).status().message(),
            "flow scale 0 must be in [1, 8]");
  EXPECT_FALSE(FlowGuidedPass::Create({.flow_scale = 9}, 2).ok());
  EXPECT_EQ(
      FlowGuidedPass::Create({.flow_preset = static_cast<FlowPreset>(3)}, 2)
          .status()
          .message(),
      "flow preset 3 must be ultrafast (0), fast (1) or medium (2)");
  auto pass = FlowGuidedPass::Create({.flow_scale = 1}, 2);
  ASSERT_TRUE(pass.ok());
  EXPECT_EQ((*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 16).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE((*pass)->Start(EdgeGuide(40), EdgeLabels(40).leftCols(1)).ok());
  ASSERT_TRUE((*pass)->Start(EdgeGuide(40), EdgeLabels(40)).ok());
  EXPECT_FALSE((*pass)->Step(EdgeGuide(40), BlurredVote(), 8, 15).ok());
}

}  // namespace
}  // namespace transeg::propagation
