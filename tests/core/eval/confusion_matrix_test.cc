#include "core/eval/confusion_matrix.h"

#include "gtest/gtest.h"

namespace transeg::eval {
namespace {

// The hand-computed case (ignore id 0):
//   gt   = 1 1 2     pred = 1 2 2
//          2 0 3            2 1 1
// Valid pairs (gt,pred): (1,1) (1,2) (2,2) (2,2) (3,1); the void pixel's
// prediction is not counted.
//   class 1: tp 1, fp 1 (gt 3), fn 1 (pred 2)  -> IoU 1/3
//   class 2: tp 2, fp 1 (gt 1), fn 0           -> IoU 2/3
//   class 3: tp 0, fp 0,        fn 1           -> IoU 0 (present)
//   class 4: never seen                          -> absent
// mIoU = (1/3 + 2/3 + 0) / 3, pixel accuracy 3/5,
// fwIoU = 2/5 * 1/3 + 2/5 * 2/3 + 1/5 * 0 = 2/5.
TEST(ConfusionMatrixTest, HandComputedCase) {
  const cv::Mat gt = (cv::Mat_<std::uint8_t>(2, 3) << 1, 1, 2, 2, 0, 3);
  const cv::Mat pred = (cv::Mat_<std::uint8_t>(2, 3) << 1, 2, 2, 2, 1, 1);
  ConfusionMatrix matrix(5, {0});
  ASSERT_TRUE(matrix.Add(gt, pred).ok());
  const SegmentationScores s = ComputeScores(matrix);
  ASSERT_EQ(s.classes.size(), 4u);  // ids 1..4, void left out
  EXPECT_EQ(s.classes[0].id, 1);
  EXPECT_EQ(s.classes[0].tp, 1);
  EXPECT_EQ(s.classes[0].fp, 1);
  EXPECT_EQ(s.classes[0].fn, 1);
  EXPECT_NEAR(s.classes[0].iou, 1.0 / 3, 1e-12);
  EXPECT_NEAR(s.classes[1].iou, 2.0 / 3, 1e-12);
  EXPECT_EQ(s.classes[2].iou, 0.0);
  EXPECT_TRUE(s.classes[2].present);
  EXPECT_FALSE(s.classes[3].present);
  EXPECT_EQ(s.present_ids, (std::vector<int>{1, 2, 3}));
  EXPECT_NEAR(s.mean_iou, 1.0 / 3, 1e-12);
  EXPECT_NEAR(s.pixel_accuracy, 3.0 / 5, 1e-12);
  EXPECT_NEAR(s.frequency_weighted_iou, 2.0 / 5, 1e-12);
  EXPECT_EQ(s.valid_pixels, 5);
}

TEST(ConfusionMatrixTest, PredictingVoidOnAValidPixelIsAMiss) {
  const cv::Mat gt = (cv::Mat_<std::uint8_t>(1, 2) << 1, 1);
  const cv::Mat pred = (cv::Mat_<std::uint8_t>(1, 2) << 1, 0);
  ConfusionMatrix matrix(2, {0});
  ASSERT_TRUE(matrix.Add(gt, pred).ok());
  const SegmentationScores s = ComputeScores(matrix);
  ASSERT_EQ(s.classes.size(), 1u);
  EXPECT_EQ(s.classes[0].fn, 1);
  EXPECT_NEAR(s.mean_iou, 0.5, 1e-12);
  EXPECT_NEAR(s.pixel_accuracy, 0.5, 1e-12);
}

TEST(ConfusionMatrixTest, AllVoidAndEmptySetsScoreZeroWithNothingPresent) {
  ConfusionMatrix matrix(3, {0});
  EXPECT_TRUE(ComputeScores(matrix).present_ids.empty());
  ASSERT_TRUE(matrix
                  .Add(cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)),
                       cv::Mat(4, 4, CV_8UC1, cv::Scalar(2)))
                  .ok());
  const SegmentationScores s = ComputeScores(matrix);
  EXPECT_TRUE(s.present_ids.empty());
  EXPECT_EQ(s.mean_iou, 0.0);
  EXPECT_EQ(s.valid_pixels, 0);
}

TEST(ConfusionMatrixTest, PredictionIsResizedWithNearest) {
  // A 2x2 prediction upsampled to 4x4 by nearest gives 2x2 blocks.
  const cv::Mat pred = (cv::Mat_<std::uint8_t>(2, 2) << 1, 2, 2, 1);
  cv::Mat gt(4, 4, CV_8UC1);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 4; ++x)
      gt.at<std::uint8_t>(y, x) = pred.at<std::uint8_t>(y / 2, x / 2);
  }
  ConfusionMatrix matrix(3, {0});
  ASSERT_TRUE(matrix.Add(gt, pred).ok());
  const SegmentationScores s = ComputeScores(matrix);
  EXPECT_EQ(s.pixel_accuracy, 1.0);
  EXPECT_EQ(s.classes[0].tp, 8);
}

TEST(ConfusionMatrixTest, RejectsOutOfRangeIdsWithoutCounting) {
  ConfusionMatrix matrix(3, {0});
  const cv::Mat gt = (cv::Mat_<std::uint8_t>(1, 2) << 1, 2);
  const cv::Mat bad = (cv::Mat_<std::uint8_t>(1, 2) << 1, 7);
  absl::Status status = matrix.Add(gt, bad);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(matrix.count(1, 1), 0);
  EXPECT_EQ(matrix.Add(bad, gt).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(matrix.Add(gt, cv::Mat(1, 2, CV_16UC1)).code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ConfusionMatrixTest, MergeEqualsSingleAccumulation) {
  cv::RNG rng(7);
  ConfusionMatrix all(6, {0, 5}), a(6, {0, 5}), b(6, {0, 5});
  for (int i = 0; i < 6; ++i) {
    cv::Mat gt(9, 11, CV_8UC1), pred(9, 11, CV_8UC1);
    rng.fill(gt, cv::RNG::UNIFORM, 0, 6);
    rng.fill(pred, cv::RNG::UNIFORM, 0, 6);
    ASSERT_TRUE(all.Add(gt, pred).ok());
    ASSERT_TRUE((i % 2 ? a : b).Add(gt, pred).ok());
  }
  a.Merge(b);
  for (int g = 0; g < 6; ++g) {
    for (int p = 0; p < 6; ++p) EXPECT_EQ(a.count(g, p), all.count(g, p));
  }
  EXPECT_EQ(all.count(5, 1), 0);  // ignored row
}

}  // namespace
}  // namespace transeg::eval
