// File: tests/core/selection/student_soft_labels_test.cc
#include "core/selection/student_soft_labels.h"

#include <map>
#include <memory>
#include <vector>

#include "core/features/builtin_feature_extractor.h"
#include "core/propagation/label_propagator.h"
#include "core/selection/students.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgproc.hpp"

namespace transeg::selection {
namespace {

using ::testing::HasSubstr;

constexpr int kFrames = 10;

// A red square moving right over a green-blue gradient; labels: square 1.
cv::Mat Frame(int t) {
  cv::Mat bgr(48, 64, CV_8UC3);
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x)
      bgr.at<cv::Vec3b>(y, x) = cv::Vec3b(4 * x, 120 + y, 30);
  }
  cv::rectangle(bgr, cv::Rect(4 + 3 * t, 12, 16, 16), cv::Scalar(20, 20, 230),
                cv::FILLED);
  return bgr;
}

cv::Mat Labels(int t) {
  cv::Mat ids = cv::Mat::zeros(48, 64, CV_8UC1);
  cv::rectangle(ids, cv::Rect(4 + 3 * t, 12, 16, 16), cv::Scalar(1),
                cv::FILLED);
  return ids;
}

class KeyframePropagationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto extractor = features::BuiltinFeatureExtractor::Create();
    ASSERT_TRUE(extractor.ok());
    extractor_ = std::move(*extractor);
  }

  FrameFeaturesFn CountingFeatures() {
    return [this](int t) -> absl::StatusOr<features::FeatureMap> {
      ++calls_[t];
      return extractor_->Extract(Frame(t));
    };
  }

  std::unique_ptr<features::BuiltinFeatureExtractor> extractor_;
  std::map<int, int> calls_;
};

TEST_F(KeyframePropagationTest, EachBatchFromItsOwnKeyframe) {
  const std::vector<int> keys = {6, 2};
  auto soft = PropagateFromKeyframes(
      kFrames, keys, CountingFeatures(),
      [](int t) -> absl::StatusOr<cv::Mat> { return Labels(t); }, {0, 1}, {});
  ASSERT_TRUE(soft.ok()) << soft.status();
  ASSERT_EQ(soft->size(), static_cast<size_t>(kFrames));
  for (int t = 0; t < kFrames; ++t) EXPECT_EQ(calls_[t], 1) << t;

  // The reference: DINO's loop run by hand, batch by batch.
  auto prop = propagation::LabelPropagator::Create({}, {0, 1});
  ASSERT_TRUE(prop.ok());
  std::vector<nn::RowMatrix> expected(kFrames);
  auto run = [&](int key, std::vector<int> frames) {
    ASSERT_TRUE((*prop)
                    ->SetKeyframe(*extractor_->Extract(Frame(key)), Labels(key))
                    .ok());
    for (int t : frames)
      expected[t] = *(*prop)->PushSoft(*extractor_->Extract(Frame(t)));
  };
  run(2, {3, 4, 5});
  run(2, {1, 0});
  run(6, {7, 8, 9});
  for (int t = 0; t < kFrames; ++t) {
    if (t == 2 || t == 6) {
      ASSERT_EQ((*soft)[t].rows(), 1) << t;
      EXPECT_EQ((*soft)[t](0, 0), 1.0f) << t;
      continue;
    }
    ASSERT_EQ((*soft)[t].rows(), expected[t].rows()) << t;
    ASSERT_EQ((*soft)[t].cols(), 2) << t;
    EXPECT_EQ(((*soft)[t] - expected[t]).cwiseAbs().maxCoeff(), 0.0f) << t;
  }

  // As the label-entropy student's propagation: keyframes are certain, and
  // propagated frames are not.
  LabelEntropyStudent student(
      [&](absl::Span<const int> k) {
        return PropagateFromKeyframes(
            kFrames, k, CountingFeatures(),
            [](int t) -> absl::StatusOr<cv::Mat> { return Labels(t); }, {0, 1},
            {});
      },
      LabelUncertaintyMeasure::kEntropy);
  auto e = student.TrainAndScore(keys);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ((*e)[2], 0.0f);
  EXPECT_EQ((*e)[6], 0.0f);
  EXPECT_GT((*e)[9], 0.0f);
}

TEST_F(KeyframePropagationTest, ErrorsNameTheFrame) {
  auto labels = [](int t) -> absl::StatusOr<cv::Mat> { return Labels(t); };
  EXPECT_THAT(PropagateFromKeyframes(kFrames, std::vector<int>{10},
                                     CountingFeatures(), labels, {0, 1}, {})
                  .status()
                  .message(),
              HasSubstr("keyframe 10"));
  EXPECT_EQ(PropagateFromKeyframes(kFrames, {}, CountingFeatures(), labels,
                                   {0, 1}, {})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  auto cancelled = PropagateFromKeyframes(
      kFrames, std::vector<int>{0},
      [this](int t) -> absl::StatusOr<features::FeatureMap> {
        if (t == 4) return absl::CancelledError("stop");
        return extractor_->Extract(Frame(t));
      },
      labels, {0, 1}, {});
  EXPECT_EQ(cancelled.status().code(), absl::StatusCode::kCancelled);
  EXPECT_THAT(cancelled.status().message(), HasSubstr("frame 4"));
  auto no_mask = PropagateFromKeyframes(
      kFrames, std::vector<int>{3}, CountingFeatures(),
      [](int) -> absl::StatusOr<cv::Mat> { return cv::Mat(); }, {0, 1}, {});
  EXPECT_EQ(no_mask.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(no_mask.status().message(), HasSubstr("frame 3"));
}

}  // namespace
}  // namespace transeg::selection
