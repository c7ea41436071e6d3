// File: tests/core/selection/propagation_keyframes_test.cc
#include "core/selection/propagation_keyframes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>

namespace transeg::selection {
namespace {

// The predicted error of frame t with `keys` (ascending) by its definition:
// no prefix sums, no DP.
double FrameErrorByDefinition(const std::vector<double>& path,
                              const std::vector<int>& keys,
                              BatchAssignment assignment, int t) {
  int before = -1, after = -1;
  for (int k : keys) {
    if (k <= t) before = k;
    if (k >= t && after < 0) after = k;
  }
  if (before < 0) before = after;  // frames before the first keyframe
  const double d1 = std::abs(path[t] - path[before]);
  if (assignment == BatchAssignment::kForward || after < 0 || after == before) {
    return d1;
  }
  const double d2 = std::abs(path[after] - path[t]);
  return d1 + d2 > 0 ? d1 * d2 / (d1 + d2) : 0.0;
}

// The sum over frames, each weighted by `weights` (empty: 1).
double ErrorByDefinition(const std::vector<double>& path,
                         const std::vector<int>& keys,
                         BatchAssignment assignment,
                         const std::vector<double>& weights = {}) {
  double total = 0.0;
  for (int t = 0; t < static_cast<int>(path.size()); ++t) {
    total += (weights.empty() ? 1.0 : weights[t]) *
             FrameErrorByDefinition(path, keys, assignment, t);
  }
  return total;
}

// The least error over every K-subset of N frames that holds every frame
// of `fixed` besides its K new ones.
double BruteForce(const std::vector<double>& path, int k,
                  BatchAssignment assignment,
                  const std::vector<int>& fixed = {},
                  const std::vector<double>& weights = {}) {
  const int n = static_cast<int>(path.size());
  unsigned required = 0;
  for (int f : fixed) required |= 1u << f;
  double best = std::numeric_limits<double>::infinity();
  for (unsigned mask = 0; mask < (1u << n); ++mask) {
    if ((mask & required) != required) continue;
    if (__builtin_popcount(mask & ~required) != k) continue;
    std::vector<int> keys;
    for (int t = 0; t < n; ++t) {
      if (mask & (1u << t)) keys.push_back(t);
    }
    best = std::min(best, ErrorByDefinition(path, keys, assignment, weights));
  }
  return best;
}

nn::RowMatrix RandomWalk(int n, int d, unsigned seed) {
  std::mt19937 rng(seed);
  std::exponential_distribution<float> jump(1.0f);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  x.row(0).setZero();
  for (int t = 1; t < n; ++t) {
    const float scale = jump(rng);  // uneven change: some frames jump
    for (int c = 0; c < d; ++c) x(t, c) = x(t - 1, c) + scale * g(rng);
  }
  return x;
}

TEST(PropagationKeyframesTest, PathIsTimeAndFeatureChange) {
  nn::RowMatrix phi(4, 1);
  phi << 0.0f, 1.0f, 1.0f, 3.0f;  // steps 1, 0, 2: mean 1
  auto path = PropagationPath(phi, 0.5);
  ASSERT_TRUE(path.ok());
  EXPECT_DOUBLE_EQ((*path)[1], 1.0);
  EXPECT_DOUBLE_EQ((*path)[2], 1.5);
  EXPECT_DOUBLE_EQ((*path)[3], 3.0);
  path = PropagationPath(phi, 0.0);
  EXPECT_DOUBLE_EQ((*path)[3], 3.0);
  EXPECT_DOUBLE_EQ((*path)[2], 2.0);
}

TEST(PropagationKeyframesTest, StepsOfAnyMeasureGiveTheSamePathAndPicks) {
  const nn::RowMatrix phi = RandomWalk(12, 3, 9);
  const std::vector<double> steps = DescriptorSteps(phi);
  ASSERT_EQ(steps.size(), 12u);
  EXPECT_EQ(steps[0], 0.0);
  EXPECT_NEAR(steps[5], (phi.row(5) - phi.row(4)).norm(), 1e-6);
  EXPECT_EQ(*PropagationPath(steps, 0.7), *PropagationPath(phi, 0.7));
  auto on_steps = SelectPropagationKeyframes(steps, 3, {});
  auto on_phi = SelectPropagationKeyframes(phi, 3, {});
  ASSERT_TRUE(on_steps.ok() && on_phi.ok());
  EXPECT_EQ(on_steps->keyframes, on_phi->keyframes);
  EXPECT_EQ(on_steps->predicted_error, on_phi->predicted_error);
  // Steps from elsewhere (a flow residual, say) are checked.
  EXPECT_EQ(PropagationPath(std::vector<double>{0.0, 1.0, -2.0}, 0.5)
                .status()
                .message(),
            "keyframes: step 2 is -2, not finite and >= 0");
  EXPECT_FALSE(SelectPropagationKeyframes(
                   std::vector<double>{0.0, std::nan(""), 1.0}, 1, {})
                   .ok());
  EXPECT_FALSE(SelectPropagationKeyframes(std::vector<double>{}, 1, {}).ok());
}

TEST(PropagationKeyframesTest, DpEqualsExhaustiveSearch) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    const nn::RowMatrix phi = RandomWalk(13, 3, seed);
    for (BatchAssignment a :
         {BatchAssignment::kBidirectional, BatchAssignment::kForward}) {
      PropagationKeyframeOptions options;
      options.assignment = a;
      options.feature_weight = 0.7;
      auto path = PropagationPath(phi, options.feature_weight);
      auto picked = SelectPropagationKeyframes(phi, 4, options);
      ASSERT_TRUE(picked.ok()) << picked.status();
      ASSERT_EQ(picked->keyframes.size(), 4u);
      ASSERT_EQ(picked->predicted_error.size(), 4u);
      for (int k = 1; k <= 4; ++k) {
        EXPECT_NEAR(picked->predicted_error[k - 1], BruteForce(*path, k, a),
                    1e-9)
            << "seed " << seed << " k " << k;
      }
      EXPECT_NEAR(ErrorByDefinition(*path, picked->keyframes, a),
                  picked->predicted_error.back(), 1e-9);
    }
  }
}

TEST(PropagationKeyframesTest, FixedKeyframesStayAndTheNewOnesAreOptimal) {
  // Later rounds: the fixed keyframes (earlier picks, annotated frames)
  // are kept, cost no budget, and the new ones minimise the error of the
  // whole set, checked against every choice of the new frames.
  const std::vector<std::vector<int>> fixed_sets = {
      {0}, {12}, {5}, {3, 9}, {0, 6, 12}, {2, 3, 4}};
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const nn::RowMatrix phi = RandomWalk(13, 3, seed);
    for (const std::vector<int>& fixed : fixed_sets) {
      for (BatchAssignment a :
           {BatchAssignment::kBidirectional, BatchAssignment::kForward}) {
        PropagationKeyframeOptions options;
        options.assignment = a;
        options.feature_weight = 0.7;
        // Given in another order than ascending: the order does not count.
        options.fixed_keyframes.assign(fixed.rbegin(), fixed.rend());
        auto path = PropagationPath(phi, options.feature_weight);
        auto picked = SelectPropagationKeyframes(phi, 3, options);
        ASSERT_TRUE(picked.ok()) << picked.status();
        SCOPED_TRACE(::testing::Message()
                     << "seed " << seed << " fixed " << fixed.size() << " at "
                     << fixed.front());
        ASSERT_EQ(picked->predicted_error.size(), 3u);
        EXPECT_NEAR(picked->fixed_error, BruteForce(*path, 0, a, fixed), 1e-9);
        for (int k = 1; k <= 3; ++k) {
          EXPECT_NEAR(picked->predicted_error[k - 1],
                      BruteForce(*path, k, a, fixed), 1e-9)
              << "k " << k;
        }
        ASSERT_EQ(picked->keyframes.size(), fixed.size() + 3);
        ASSERT_EQ(picked->added.size(), 3u);
        for (int f : fixed) {
          EXPECT_EQ(
              std::count(picked->keyframes.begin(), picked->keyframes.end(), f),
              1);
          EXPECT_EQ(std::count(picked->added.begin(), picked->added.end(), f),
                    0);
        }
        EXPECT_TRUE(
            std::is_sorted(picked->keyframes.begin(), picked->keyframes.end()));
        EXPECT_NEAR(ErrorByDefinition(*path, picked->keyframes, a),
                    picked->predicted_error.back(), 1e-9);
      }
    }
  }
}

TEST(PropagationKeyframesTest,
     FixedKeyframesAloneAndTheFreeFramesClipTheBudget) {
  nn::RowMatrix phi = RandomWalk(6, 2, 7);
  PropagationKeyframeOptions options;
  options.fixed_keyframes = {1, 4};
  auto only = SelectPropagationKeyframes(phi, 0, options);
  ASSERT_TRUE(only.ok()) << only.status();
  EXPECT_EQ(only->keyframes, (std::vector<int>{1, 4}));
  EXPECT_TRUE(only->added.empty());
  EXPECT_TRUE(only->predicted_error.empty());
  auto path = PropagationPath(phi, options.feature_weight);
  EXPECT_NEAR(only->fixed_error,
              ErrorByDefinition(*path, {1, 4}, BatchAssignment::kBidirectional),
              1e-9);
  // 4 free frames: a budget of 9 gives them all, and no error is left.
  auto all = SelectPropagationKeyframes(phi, 9, options);
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->keyframes, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(all->added, (std::vector<int>{0, 2, 3, 5}));
  ASSERT_EQ(all->predicted_error.size(), 4u);
  EXPECT_DOUBLE_EQ(all->predicted_error.back(), 0.0);
  // Without fixed keyframes, the base error is infinite.
  auto none = SelectPropagationKeyframes(phi, 2, {});
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(std::isinf(none->fixed_error));
  EXPECT_EQ(none->added, none->keyframes);
}

TEST(PropagationKeyframesTest, AFirstPickCountsAsNewAndTheRestAreOptimal) {
  const nn::RowMatrix phi = RandomWalk(12, 3, 5);
  for (const std::vector<int>& fixed :
       {std::vector<int>{}, std::vector<int>{2, 9}}) {
    PropagationKeyframeOptions options;
    options.fixed_keyframes = fixed;
    options.first_new = 6;
    auto path = PropagationPath(phi, options.feature_weight);
    auto picked = SelectPropagationKeyframes(phi, 3, options);
    ASSERT_TRUE(picked.ok()) << picked.status();
    std::vector<int> with_first = fixed;
    with_first.push_back(6);
    const BatchAssignment a = BatchAssignment::kBidirectional;
    ASSERT_EQ(picked->predicted_error.size(), 3u);
    for (int j = 1; j <= 3; ++j) {
      EXPECT_NEAR(picked->predicted_error[j - 1],
                  BruteForce(*path, j - 1, a, with_first), 1e-9);
    }
    if (fixed.empty()) {
      EXPECT_TRUE(std::isinf(picked->fixed_error));
    } else {
      EXPECT_NEAR(picked->fixed_error, BruteForce(*path, 0, a, fixed), 1e-9);
    }
    ASSERT_EQ(picked->added.size(), 3u);
    EXPECT_EQ(std::count(picked->added.begin(), picked->added.end(), 6), 1);
    EXPECT_TRUE(std::is_sorted(picked->added.begin(), picked->added.end()));
    EXPECT_EQ(picked->keyframes.size(), fixed.size() + 3);
  }
  PropagationKeyframeOptions bad;
  bad.fixed_keyframes = {6};
  bad.first_new = 6;
  EXPECT_FALSE(SelectPropagationKeyframes(phi, 2, bad).ok());
  bad.fixed_keyframes = {};
  EXPECT_FALSE(SelectPropagationKeyframes(phi, 0, bad).ok());
  bad.first_new = 12;
  EXPECT_EQ(SelectPropagationKeyframes(phi, 2, bad).status().message(),
            "keyframes: first pick 12 is outside 0..11");
}

TEST(PropagationKeyframesTest, TimeAloneKeepsKeyframesInsideTheBatches) {
  // 16 identical frames, 4 keyframes, bidirectional: the optimum (checked
  // by exhaustive search) keeps the first and last keyframes 1-2 frames in
  // from the ends, and beats even spacing (0, 4, 8, 12).
  const nn::RowMatrix phi = nn::RowMatrix::Zero(16, 2);
  auto picked = SelectPropagationKeyframes(phi, 4, {});
  ASSERT_TRUE(picked.ok());
  std::vector<double> path(16);
  for (int t = 0; t < 16; ++t) path[t] = t;
  EXPECT_NEAR(picked->predicted_error.back(),
              BruteForce(path, 4, BatchAssignment::kBidirectional), 1e-9);
  EXPECT_LT(
      picked->predicted_error.back(),
      ErrorByDefinition(path, {0, 4, 8, 12}, BatchAssignment::kBidirectional));
  EXPECT_GE(picked->keyframes.front(), 1);
  EXPECT_LE(picked->keyframes.front(), 2);
  EXPECT_GE(picked->keyframes.back(), 13);
  EXPECT_LE(picked->keyframes.back(), 14);
  // Forward batches: frames before the first keyframe come backward from
  // it, so it sits a little in, and each keyframe starts its batch.
  picked = SelectPropagationKeyframes(
      nn::RowMatrix::Zero(15, 2), 3, {.assignment = BatchAssignment::kForward});
  EXPECT_EQ(picked->keyframes, (std::vector<int>{3, 7, 11}));  // 6+6+6+6
}

TEST(PropagationKeyframesTest, SceneCutGetsAKeyframeOnEachSide) {
  // Frames 0..7 one scene, 8..19 another; with feature weight 1 the cut is
  // the whole path, and one keyframe per scene.
  nn::RowMatrix phi = nn::RowMatrix::Zero(20, 1);
  for (int t = 8; t < 20; ++t) phi(t, 0) = 10.0f;
  auto picked = SelectPropagationKeyframes(phi, 2, {.feature_weight = 1.0});
  ASSERT_TRUE(picked.ok());
  ASSERT_EQ(picked->keyframes.size(), 2u);
  EXPECT_LT(picked->keyframes[0], 8);
  EXPECT_GE(picked->keyframes[1], 8);
  EXPECT_NEAR(picked->predicted_error.back(), 0.0, 1e-9);
}

TEST(PropagationKeyframesTest, BudgetClippedToTheFrames) {
  auto picked = SelectPropagationKeyframes(nn::RowMatrix::Zero(3, 1), 5, {});
  ASSERT_TRUE(picked.ok());
  EXPECT_EQ(picked->keyframes, (std::vector<int>{0, 1, 2}));
  EXPECT_DOUBLE_EQ(picked->predicted_error.back(), 0.0);
}

TEST(PropagationKeyframesTest, UniformKeyframesAreEvenlySpacedFromZero) {
  EXPECT_EQ(UniformKeyframes(30, 3), (std::vector<int>{0, 10, 20}));
  EXPECT_EQ(UniformKeyframes(50, 3), (std::vector<int>{0, 16, 33}));
  EXPECT_EQ(UniformKeyframes(24, 5), (std::vector<int>{0, 4, 9, 14, 19}));
  EXPECT_EQ(UniformKeyframes(4, 9), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_TRUE(UniformKeyframes(10, 0).empty());
  EXPECT_TRUE(UniformKeyframes(0, 3).empty());
}

TEST(PropagationKeyframesTest, AllocateBudgetByMarginalGain) {
  // Sequence 0 gains 10 then 1; sequence 1 gains 4 then 3.
  const std::vector<std::vector<double>> errors = {{20, 10, 9}, {10, 6, 3}};
  EXPECT_EQ(*AllocateBudget(errors, 2), (std::vector<int>{1, 1}));
  EXPECT_EQ(*AllocateBudget(errors, 3), (std::vector<int>{2, 1}));
  EXPECT_EQ(*AllocateBudget(errors, 4), (std::vector<int>{2, 2}));
  EXPECT_EQ(*AllocateBudget(errors, 5), (std::vector<int>{2, 3}));
  EXPECT_EQ(*AllocateBudget(errors, 6), (std::vector<int>{3, 3}));
}

TEST(PropagationKeyframesTest, AllocateBudgetAroundExistingKeyframes) {
  // Sequence 0 has keyframes (error 8 without new ones), sequence 1 none.
  const std::vector<double> base = {8, std::numeric_limits<double>::infinity()};
  const std::vector<std::vector<double>> errors = {{2, 1}, {10, 9}};
  // Sequence 1 must get one; the next goes where it gains most (6 > 1).
  EXPECT_EQ(*AllocateBudget(base, errors, 1), (std::vector<int>{0, 1}));
  EXPECT_EQ(*AllocateBudget(base, errors, 2), (std::vector<int>{1, 1}));
  EXPECT_EQ(*AllocateBudget(base, errors, 3), (std::vector<int>{2, 1}));
  EXPECT_EQ(*AllocateBudget(base, errors, 4), (std::vector<int>{2, 2}));
  // Every sequence with keyframes: a budget may skip them all but one.
  EXPECT_EQ(*AllocateBudget({5, 3}, {{4}, {1}}, 1), (std::vector<int>{0, 1}));
  EXPECT_EQ(*AllocateBudget({5, 3}, {{}, {1}}, 1), (std::vector<int>{0, 1}));
  EXPECT_FALSE(AllocateBudget(base, errors, 0).ok());  // Sequence 1 needs 1.
  EXPECT_FALSE(AllocateBudget(base, errors, 5).ok());
  EXPECT_FALSE(AllocateBudget({1.0}, errors, 2).ok());
  EXPECT_FALSE(
      AllocateBudget({std::numeric_limits<double>::infinity()}, {{}}, 1).ok());
}

TEST(PropagationKeyframesTest, WeightedFramesGiveTheExhaustiveOptimum) {
  // Frame weights (some 0) with and without fixed keyframes, both
  // assignments, against every choice of the new frames.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const nn::RowMatrix phi = RandomWalk(13, 3, seed);
    std::vector<double> weights(13);
    for (double& w : weights) w = u(rng) < 0.4 ? 0.0 : u(rng);
    for (const std::vector<int>& fixed :
         {std::vector<int>{}, std::vector<int>{3, 9}}) {
      for (BatchAssignment a :
           {BatchAssignment::kBidirectional, BatchAssignment::kForward}) {
        PropagationKeyframeOptions options;
        options.assignment = a;
        options.fixed_keyframes = fixed;
        options.frame_weights = weights;
        auto path = PropagationPath(phi, options.feature_weight);
        auto picked = SelectPropagationKeyframes(phi, 3, options);
        ASSERT_TRUE(picked.ok()) << picked.status();
        SCOPED_TRACE(::testing::Message()
                     << "seed " << seed << " fixed " << fixed.size());
        for (int k = 1; k <= 3; ++k) {
          EXPECT_NEAR(picked->predicted_error[k - 1],
                      BruteForce(*path, k, a, fixed, weights), 1e-9);
        }
        EXPECT_NEAR(ErrorByDefinition(*path, picked->keyframes, a, weights),
                    picked->predicted_error.back(), 1e-9);
      }
    }
  }
  // Equal weights scale the error and keep the picks.
  const nn::RowMatrix phi = RandomWalk(20, 3, 4);
  auto plain = SelectPropagationKeyframes(phi, 4, {});
  auto scaled = SelectPropagationKeyframes(
      phi, 4, {.frame_weights = std::vector<double>(20, 2.5)});
  ASSERT_TRUE(plain.ok() && scaled.ok());
  EXPECT_EQ(plain->keyframes, scaled->keyframes);
  EXPECT_NEAR(scaled->predicted_error.back(),
              2.5 * plain->predicted_error.back(), 1e-9);
}

TEST(PropagationKeyframesTest, DisagreementWeightsCalibrateTheModelPerFrame) {
  const nn::RowMatrix phi = RandomWalk(13, 3, 7);
  const std::vector<double> steps = DescriptorSteps(phi);
  const std::vector<int> keys = {9, 2};  // any order
  std::vector<std::optional<double>> d(13);
  const std::vector<double> measured = {0.1, 0.0, 0.3, 0.2, 0.05, 0.4};
  for (int t = 3; t <= 8; ++t) d[t] = measured[t - 3];
  auto weights = DisagreementWeights(steps, keys, d, {});
  ASSERT_TRUE(weights.ok()) << weights.status();
  ASSERT_EQ(weights->size(), 13u);
  const std::vector<double> path = *PropagationPath(steps, 0.5);
  const std::vector<int> sorted = {2, 9};
  // w(t) = D(t) / v(t) / (sum D / sum v) between the keyframes, 1 elsewhere.
  double sum_d = 0.0, sum_v = 0.0;
  for (int t = 3; t <= 8; ++t) {
    sum_d += *d[t];
    sum_v += FrameErrorByDefinition(path, sorted,
                                    BatchAssignment::kBidirectional, t);
  }
  for (int t = 0; t < 13; ++t) {
    const double v = FrameErrorByDefinition(path, sorted,
                                            BatchAssignment::kBidirectional, t);
    const double expected =
        d[t].has_value() ? *d[t] / v / (sum_d / sum_v) : 1.0;
    EXPECT_NEAR((*weights)[t], expected, 1e-12) << "frame " << t;
  }
  // Nothing measured, or the passes agree everywhere: the model as it is.
  for (int t = 3; t <= 8; ++t) d[t] = 0.0;
  EXPECT_EQ(*DisagreementWeights(steps, keys, d, {}),
            std::vector<double>(13, 1.0));
  EXPECT_EQ(*DisagreementWeights(steps, keys,
                                 std::vector<std::optional<double>>(13), {}),
            std::vector<double>(13, 1.0));
}

TEST(PropagationKeyframesTest, LaterRoundsInsertWhereThePassesDisagree) {
  // Time alone (a steady path): keyframes 5, 15, 25 of 31 frames. Where
  // the measured disagreement is, the next keyframe goes: into the batch
  // 15..25 when its frames disagree, into 5..15 when those do.
  const std::vector<double> steps(31, 0.0);
  const std::vector<int> keys = {5, 15, 25};
  for (const auto& [noisy, quiet] :
       {std::pair<int, int>{15, 5}, std::pair<int, int>{5, 15}}) {
    std::vector<std::optional<double>> d(31);
    for (int t = noisy + 1; t < noisy + 10; ++t) d[t] = 0.5;
    for (int t = quiet + 1; t < quiet + 10; ++t) d[t] = 0.01;
    auto weights = DisagreementWeights(steps, keys, d, {});
    ASSERT_TRUE(weights.ok()) << weights.status();
    auto picked = SelectPropagationKeyframes(
        steps, 1, {.fixed_keyframes = keys, .frame_weights = *weights});
    ASSERT_TRUE(picked.ok()) << picked.status();
    ASSERT_EQ(picked->added.size(), 1u);
    EXPECT_GT(picked->added[0], noisy);
    EXPECT_LT(picked->added[0], noisy + 10);
  }
}

TEST(PropagationKeyframesTest, Errors) {
  EXPECT_FALSE(SelectPropagationKeyframes(nn::RowMatrix(0, 2), 1, {}).ok());
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 0, {}).ok());
  EXPECT_FALSE(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1,
                                          {.feature_weight = 1.5})
                   .ok());
  PropagationKeyframeOptions fixed;
  fixed.fixed_keyframes = {4};
  EXPECT_EQ(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1, fixed)
                .status()
                .message(),
            "keyframes: fixed keyframe 4 is outside 0..3");
  fixed.fixed_keyframes = {1, 1};
  EXPECT_EQ(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1, fixed)
                .status()
                .message(),
            "keyframes: fixed keyframe 1 is given twice");
  fixed.fixed_keyframes = {1};
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), -1, fixed).ok());
  EXPECT_EQ(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1,
                                       {.frame_weights = {1.0, 1.0}})
                .status()
                .message(),
            "keyframes: 2 frame weights for 4 frames");
  EXPECT_EQ(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1,
                                       {.frame_weights = {1.0, -1.0, 1.0, 1.0}})
                .status()
                .message(),
            "keyframes: frame weight 1 is -1, not finite and >= 0");
  const std::vector<double> steps(4, 0.0);
  std::vector<std::optional<double>> d(4);
  EXPECT_FALSE(DisagreementWeights(steps, {}, d, {}).ok());
  EXPECT_EQ(DisagreementWeights(steps, {0, 4}, d, {}).status().message(),
            "keyframes: keyframe 4 is outside 0..3");
  EXPECT_EQ(DisagreementWeights(steps, {1, 1}, d, {}).status().message(),
            "keyframes: keyframe 1 is given twice");
  EXPECT_FALSE(DisagreementWeights(steps, {0}, {std::nullopt}, {}).ok());
  d[2] = 1.5;
  EXPECT_EQ(DisagreementWeights(steps, {0, 3}, d, {}).status().message(),
            "keyframes: disagreement of frame 2 is 1.5, not in [0, 1]");
  EXPECT_FALSE(AllocateBudget({}, 1).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {}}, 2).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {2.0}}, 1).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {2.0}}, 3).ok());
}

}  // namespace
}  // namespace transeg::selection
