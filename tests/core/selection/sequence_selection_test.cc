// File: tests/core/selection/sequence_selection_test.cc
#include "core/selection/sequence_selection.h"

#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/selection/random_pool.h"

namespace transeg::selection {
namespace {

using ::testing::HasSubstr;

std::vector<int> Keys(const SequenceSelection& s) {
  std::vector<int> out;
  for (const Pick& p : s.picks) out.push_back(p.index);
  return out;
}

TEST(SplitIntoBatchesTest, OneBatchPerSortedKeyframeCoveringTheSequence) {
  auto batches = SplitIntoBatches(10, {7, 2, 4});
  ASSERT_TRUE(batches.ok());
  ASSERT_EQ(batches->size(), 3u);
  EXPECT_EQ((*batches)[0].keyframe, 2);
  EXPECT_EQ((*batches)[0].begin, 0);  // Frames before the first keyframe.
  EXPECT_EQ((*batches)[0].end, 4);
  EXPECT_EQ((*batches)[1].begin, 4);
  EXPECT_EQ((*batches)[1].end, 7);
  EXPECT_EQ((*batches)[2].keyframe, 7);
  EXPECT_EQ((*batches)[2].end, 10);
  // The check propagation_keyframes.h's fixed keyframes get too
  // (frame_indices.h).
  EXPECT_EQ(SplitIntoBatches(10, {3, 7, 3}).status().message(),
            "selection: keyframe 3 is given twice");
  EXPECT_EQ(SplitIntoBatches(10, {10}).status().message(),
            "selection: keyframe 10 is outside 0..9");
  EXPECT_EQ(SplitIntoBatches(10, {-1, 4}).status().message(),
            "selection: keyframe -1 is outside 0..9");
}

TEST(SelectPerSequenceTest, EachSequenceIsItsOwnFps) {
  const nn::RowMatrix x = RandomPool(50, 4, 3);
  auto out = SelectPerSequence(x, {}, {20, 30}, {4, 6}, {});
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->size(), 2u);
  auto a = FarthestPointSampling(x.topRows(20), {}, 4, {});
  auto b = FarthestPointSampling(x.bottomRows(30), {}, 6, {});
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<int> ka, kb;
  for (const Pick& p : *a) ka.push_back(p.index);
  for (const Pick& p : *b) kb.push_back(p.index);
  EXPECT_EQ(Keys((*out)[0]), ka);
  EXPECT_EQ(Keys((*out)[1]), kb);
  EXPECT_EQ((*out)[1].picks[0].index, 0);  // Default first pick: frame 0.
  EXPECT_EQ((*out)[1].batches.size(), 6u);
}

TEST(SelectGlobalTest, SeedsEverySequenceThenSharesTheBudget) {
  // Sequence 1 is spread out, sequence 0 nearly constant: the global budget
  // should go almost entirely to sequence 1.
  nn::RowMatrix x = RandomPool(40, 3, 8);
  x.topRows(20) *= 0.001f;
  auto out = SelectGlobal(x, {}, {20, 20}, 8, {});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ((*out)[0].picks[0].index, 0);
  EXPECT_EQ((*out)[1].picks[0].index, 0);
  EXPECT_EQ((*out)[0].picks.size() + (*out)[1].picks.size(), 8u);
  EXPECT_GE((*out)[1].picks.size(), 6u);
  EXPECT_THAT(SelectGlobal(x, {}, {20, 20}, 1, {}).status().message(),
              HasSubstr("below one keyframe"));
}

TEST(SelectPerSequenceTest, SeedsReplaceTheFirstPickAndCountInTheBudget) {
  const nn::RowMatrix x = RandomPool(50, 4, 5);
  SequenceSelectionOptions options;
  options.seeds = {{3, 7}, {}};
  auto out = SelectPerSequence(x, {}, {20, 30}, {5, 4}, options);
  ASSERT_TRUE(out.ok()) << out.status();
  FpsOptions fps;
  fps.selected = {3, 7};
  auto a = FarthestPointSampling(x.topRows(20), {}, 5, fps);
  auto b = FarthestPointSampling(x.bottomRows(30), {}, 4, {});
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<int> ka, kb;
  for (const Pick& p : *a) ka.push_back(p.index);
  for (const Pick& p : *b) kb.push_back(p.index);
  EXPECT_EQ(Keys((*out)[0]), ka);
  EXPECT_EQ((*out)[0].picks[1].score, 0.0);  // Seeds keep zero scores.
  EXPECT_EQ(Keys((*out)[1]), kb);
  EXPECT_EQ((*out)[0].pool_rank, (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ((*out)[1].pool_rank, (std::vector<int>{5, 6, 7, 8}));
  options.seeds = {{3}};
  EXPECT_THAT(
      SelectPerSequence(x, {}, {20, 30}, {5, 4}, options).status().message(),
      HasSubstr("seeds for 1 sequences but there are 2"));
}

TEST(SelectGlobalTest, SeedsAndPoolRanksFollowTheSingleFps) {
  const nn::RowMatrix x = RandomPool(40, 3, 9);
  SequenceSelectionOptions options;
  options.seeds = {{}, {4, 11}};
  options.first = 2;
  auto out = SelectGlobal(x, {}, {20, 20}, 9, options);
  ASSERT_TRUE(out.ok()) << out.status();
  // The same FPS over the pool, seeded with row 2 of sequence 0 and rows
  // 4, 11 of sequence 1 (pool rows 24, 31).
  FpsOptions fps;
  fps.selected = {2, 24, 31};
  auto pool = FarthestPointSampling(x, {}, 9, fps);
  ASSERT_TRUE(pool.ok()) << pool.status();
  std::vector<std::vector<int>> expected_rows(2), expected_ranks(2);
  for (size_t k = 0; k < pool->size(); ++k) {
    const int row = (*pool)[k].index;
    const int t = row >= 20 ? 1 : 0;
    expected_rows[t].push_back(row - 20 * t);
    expected_ranks[t].push_back(static_cast<int>(k));
  }
  for (int t = 0; t < 2; ++t) {
    EXPECT_EQ(Keys((*out)[t]), expected_rows[t]) << t;
    EXPECT_EQ((*out)[t].pool_rank, expected_ranks[t]) << t;
  }
  options.seeds = {{}, {20}};
  EXPECT_THAT(SelectGlobal(x, {}, {20, 20}, 9, options).status().message(),
              HasSubstr("seed 20 is outside sequence 1"));
}

TEST(SelectPerSequenceTest, BadInputsNameTheSequence) {
  const nn::RowMatrix x = RandomPool(10, 2, 1);
  EXPECT_THAT(SelectPerSequence(x, {}, {4, 6}, {2, 7}, {}).status().message(),
              HasSubstr("sequence 1"));
  EXPECT_THAT(SelectPerSequence(x, {}, {4, 5}, {2, 2}, {}).status().message(),
              HasSubstr("add up to 9"));
  EXPECT_THAT(SelectPerSequence(x, {}, {10}, {2, 2}, {}).status().message(),
              HasSubstr("2 budgets for 1"));
  EXPECT_THAT(SelectGlobal(x, {}, {4, 6}, 3, {.first = 5}).status().message(),
              HasSubstr("outside sequence 0"));
}

}  // namespace
}  // namespace transeg::selection
