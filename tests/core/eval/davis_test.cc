#include "core/eval/davis.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace transeg::eval {
namespace {

cv::Mat Rect(cv::Size size, cv::Rect r, int value = 1) {
  cv::Mat m(size, CV_8UC1, cv::Scalar(0));
  m(r).setTo(value);
  return m;
}

TEST(DavisTest, RegionSimilarityCases) {
  const cv::Size size(10, 10);
  const cv::Mat empty(size, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(RegionSimilarity(empty, empty), 1.0);  // both empty
  const cv::Mat a = Rect(size, {0, 0, 2, 2});      // 4 px
  const cv::Mat b = Rect(size, {1, 0, 2, 2});      // overlaps 2 px
  EXPECT_NEAR(RegionSimilarity(a, b), 2.0 / 6, 1e-12);
  EXPECT_EQ(RegionSimilarity(a, empty), 0.0);
  EXPECT_EQ(RegionSimilarity(a, Rect(size, {5, 5, 2, 2})), 0.0);
  // Void pixels leave both intersection and union.
  const cv::Mat void_mask = Rect(size, {2, 0, 1, 2});
  EXPECT_NEAR(RegionSimilarity(a, b, void_mask), 2.0 / 4, 1e-12);
}

TEST(DavisTest, BoundaryMapMatchesSeg2bmapByHand) {
  cv::Mat seg(4, 4, CV_8UC1, cv::Scalar(0));
  seg(cv::Rect(1, 1, 2, 2)).setTo(1);
  const cv::Mat expected = (cv::Mat_<std::uint8_t>(4, 4) << 1, 1, 1, 0,  //
                            1, 0, 1, 0,                                  //
                            1, 1, 1, 0,                                  //
                            0, 0, 0, 0);
  EXPECT_EQ(cv::norm(BoundaryMap(seg), expected, cv::NORM_INF), 0.0);
  // A full mask has no boundary (shifted copies beyond the edge are 0, but
  // the last row/column rules only compare inside the image).
  cv::Mat full(3, 3, CV_8UC1, cv::Scalar(1));
  const cv::Mat full_expected = (cv::Mat_<std::uint8_t>(3, 3) << 0, 0, 0,  //
                                 0, 0, 0,                                  //
                                 0, 0, 0);
  EXPECT_EQ(cv::norm(BoundaryMap(full), full_expected, cv::NORM_INF), 0.0);
}

TEST(DavisTest, BoundaryToleranceAsResearchNotes) {
  EXPECT_EQ(BoundaryTolerance({854, 480}), 8);
  EXPECT_EQ(BoundaryTolerance({1920, 1200}), 19);
  EXPECT_EQ(BoundaryTolerance({688, 550}), 8);
}

TEST(DavisTest, BoundaryMeasureEmptyCases) {
  const cv::Size size(40, 30);
  const cv::Mat empty(size, CV_8UC1, cv::Scalar(0));
  const cv::Mat box = Rect(size, {5, 5, 10, 10});
  EXPECT_EQ(BoundaryMeasure(empty, empty), 1.0);  // P = R = 1
  EXPECT_EQ(BoundaryMeasure(box, empty), 0.0);    // P = 1, R = 0
  EXPECT_EQ(BoundaryMeasure(empty, box), 0.0);    // P = 0, R = 1
  EXPECT_EQ(BoundaryMeasure(box, box), 1.0);
}

TEST(DavisTest, BoundaryMeasureTolerance) {
  // 40x30: tolerance ceil(0.008 * 50) = 1 px.
  const cv::Size size(40, 30);
  ASSERT_EQ(BoundaryTolerance(size), 1);
  const cv::Mat gt = Rect(size, {5, 5, 10, 10});
  // Shifted by one pixel: every boundary pixel is within the disk of 1.
  EXPECT_EQ(BoundaryMeasure(gt, Rect(size, {6, 5, 10, 10})), 1.0);
  // Far away: nothing matches, P = R = 0, F = 0.
  EXPECT_EQ(BoundaryMeasure(gt, Rect(size, {25, 15, 10, 10})), 0.0);
  // Shifted by 3: some boundary pixels match, some do not; precision and
  // recall are counted by brute force (pairs within distance 1).
  const cv::Mat pred = Rect(size, {8, 5, 10, 10});
  const cv::Mat bg = BoundaryMap(gt), bp = BoundaryMap(pred);
  int matched_p = 0, matched_g = 0;
  std::vector<cv::Point> pg, pp;
  cv::findNonZero(bg, pg);
  cv::findNonZero(bp, pp);
  auto near = [](const cv::Point& a, const std::vector<cv::Point>& set) {
    for (const cv::Point& b : set) {
      if ((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) <= 1)
        return true;
    }
    return false;
  };
  for (const cv::Point& p : pp) matched_p += near(p, pg);
  for (const cv::Point& g : pg) matched_g += near(g, pp);
  const double precision = static_cast<double>(matched_p) / pp.size();
  const double recall = static_cast<double>(matched_g) / pg.size();
  ASSERT_GT(precision, 0);
  ASSERT_LT(precision, 1);
  EXPECT_NEAR(BoundaryMeasure(gt, pred),
              2 * precision * recall / (precision + recall), 1e-12);
}

TEST(DavisTest, StatisticsHandComputed) {
  // N = 5: quarters cut at ids 0,1,2,3,4; bins [0:2] and [3:5].
  const Statistics s = ComputeStatistics({1, 1, 0.4, 0.2, 0});
  EXPECT_NEAR(s.mean, 0.52, 1e-12);
  EXPECT_NEAR(s.recall, 0.4, 1e-12);
  EXPECT_NEAR(s.decay, 1.0 - 0.1, 1e-12);
  // One frame: every bin is that frame.
  const Statistics one = ComputeStatistics({0.7});
  EXPECT_NEAR(one.mean, 0.7, 1e-12);
  EXPECT_EQ(one.recall, 1.0);
  EXPECT_EQ(one.decay, 0.0);
}

TEST(DavisTest, DecayPast256FramesDoesNotOverflow) {
  // N = 300: linspace(1,300,5) = 1, 75.75, 150.5, 225.25, 300, so the bins
  // start at 0, 75, 150, 224 and the last is values[224:300]. The official
  // uint8 indices would wrap 299 to 43 and leave the last bin empty.
  std::vector<double> values(300, 0.0);
  for (int i = 0; i <= 75; ++i) values[i] = 1.0;
  const Statistics s = ComputeStatistics(values);
  EXPECT_EQ(s.decay, 1.0);
  // One value inside the last bin moves it by 1/76.
  values[224] = 1.0;
  EXPECT_NEAR(ComputeStatistics(values).decay, 1.0 - 1.0 / 76, 1e-12);
  values[223] = 1.0;  // just before the last bin: no effect on it
  EXPECT_NEAR(ComputeStatistics(values).decay, 1.0 - 1.0 / 76, 1e-12);
}

TEST(DavisTest, SemiSupervisedSequenceObjectsAndErrors) {
  const cv::Size size(60, 40);
  cv::Mat first = Rect(size, {5, 5, 10, 10}, 1);
  first(cv::Rect(30, 10, 8, 8)).setTo(2);
  first(cv::Rect(0, 0, 2, 2)).setTo(255);  // void is not an object
  absl::StatusOr<SemiSupervisedSequence> seq =
      SemiSupervisedSequence::Create("toy", first);
  ASSERT_TRUE(seq.ok()) << seq.status();
  EXPECT_EQ(seq->num_objects(), 2);
  EXPECT_EQ(seq->Finish().status().code(),
            absl::StatusCode::kFailedPrecondition);
  // Frame 1 perfect (the GT without its void); frame 2 loses object 2.
  cv::Mat perfect = first.clone();
  perfect.setTo(0, first == 255);
  ASSERT_TRUE(seq->AddFrame(first, perfect).ok());
  // A predicted 255 is an id above the object count, not void.
  EXPECT_EQ(seq->AddFrame(first, first).code(),
            absl::StatusCode::kInvalidArgument);
  cv::Mat lost = perfect.clone();
  lost.setTo(0, first == 2);
  ASSERT_TRUE(seq->AddFrame(first, lost).ok());
  EXPECT_EQ(seq->AddFrame(first, Rect(size, {0, 0, 3, 3}, 3)).code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<std::vector<ObjectResult>> results = seq->Finish();
  ASSERT_TRUE(results.ok());
  ASSERT_EQ(results->size(), 2u);
  EXPECT_EQ((*results)[0].name, "toy_1");
  EXPECT_EQ((*results)[0].j, (std::vector<double>{1.0, 1.0}));
  EXPECT_EQ((*results)[1].j, (std::vector<double>{1.0, 0.0}));
  EXPECT_EQ((*results)[1].f, (std::vector<double>{1.0, 0.0}));
  EXPECT_EQ((*results)[1].j_stats.mean, 0.5);
  const DavisSummary summary = Summarise(*results);
  EXPECT_NEAR(summary.j.mean, 0.75, 1e-12);
  EXPECT_NEAR(summary.j_and_f, 0.75, 1e-12);

  EXPECT_EQ(SemiSupervisedSequence::Create(
                "none", cv::Mat(size, CV_8UC1, cv::Scalar(255)))
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::eval
