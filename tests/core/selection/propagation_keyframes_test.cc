// File: tests/core/selection/propagation_keyframes_test.cc
#include "core/selection/propagation_keyframes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace transeg::selection {
namespace {

// The predicted error of `keys` (ascending) by its definition, frame by
// frame: no prefix sums, no DP.
double ErrorByDefinition(const std::vector<double>& path,
                         const std::vector<int>& keys,
                         BatchAssignment assignment) {
  double total = 0.0;
  for (int t = 0; t < static_cast<int>(path.size()); ++t) {
    int before = -1, after = -1;
    for (int k : keys) {
      if (k <= t) before = k;
      if (k >= t && after < 0) after = k;
    }
    if (before < 0) before = after;  // frames before the first keyframe
    const double d1 = std::abs(path[t] - path[before]);
    if (assignment == BatchAssignment::kForward || after < 0 ||
        after == before) {
      total += d1;
      continue;
    }
    const double d2 = std::abs(path[after] - path[t]);
    total += d1 + d2 > 0 ? d1 * d2 / (d1 + d2) : 0.0;
  }
  return total;
}

// The least error over every K-subset of N frames that holds every frame
// of `fixed` besides its K new ones.
double BruteForce(const std::vector<double>& path, int k,
                  BatchAssignment assignment,
                  const std::vector<int>& fixed = {}) {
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
    best = std::min(best, ErrorByDefinition(path, keys, assignment));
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

TEST(PropagationKeyframesTest, Errors) {
  EXPECT_FALSE(SelectPropagationKeyframes(nn::RowMatrix(0, 2), 1, {}).ok());
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 0, {}).ok());
  EXPECT_FALSE(SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1,
                                          {.feature_weight = 1.5})
                   .ok());
  PropagationKeyframeOptions fixed;
  fixed.fixed_keyframes = {4};
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1, fixed).ok());
  fixed.fixed_keyframes = {1, 1};
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), 1, fixed).ok());
  fixed.fixed_keyframes = {1};
  EXPECT_FALSE(
      SelectPropagationKeyframes(nn::RowMatrix::Zero(4, 2), -1, fixed).ok());
  EXPECT_FALSE(AllocateBudget({}, 1).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {}}, 2).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {2.0}}, 1).ok());
  EXPECT_FALSE(AllocateBudget({{1.0}, {2.0}}, 3).ok());
}

}  // namespace
}  // namespace transeg::selection
