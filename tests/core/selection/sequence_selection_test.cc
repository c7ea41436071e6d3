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
  EXPECT_THAT(SplitIntoBatches(10, {3, 3}).status().message(),
              HasSubstr("twice"));
  EXPECT_THAT(SplitIntoBatches(10, {10}).status().message(),
              HasSubstr("keyframe 10"));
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
