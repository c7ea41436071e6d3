#include "core/data/synthetic.h"

#include <map>
#include <set>

#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::data {
namespace {

SyntheticSequence Make(const SyntheticOptions& options) {
  absl::StatusOr<SyntheticSequence> seq = SyntheticSequence::Create(options);
  EXPECT_TRUE(seq.ok()) << seq.status();
  return *seq;
}

bool Same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(SyntheticTest, IdenticalAcrossRunsWithOneSeed) {
  SyntheticOptions options;
  options.num_frames = 12;
  options.width = 160;
  options.height = 96;
  options.seed = 42;
  const SyntheticSequence a = Make(options), b = Make(options);
  options.seed = 43;
  const SyntheticSequence other = Make(options);
  // Rendered in different orders: frames depend on nothing but the index.
  for (int i : {11, 0, 5}) {
    absl::StatusOr<SyntheticFrame> fa = a.Frame(i);
    ASSERT_TRUE(fa.ok());
    for (int j = 0; j <= i; ++j) ASSERT_TRUE(b.Frame(j).ok());
    absl::StatusOr<SyntheticFrame> fb = b.Frame(i);
    ASSERT_TRUE(fb.ok());
    EXPECT_TRUE(Same(fa->image, fb->image)) << i;
    EXPECT_TRUE(Same(fa->labels, fb->labels)) << i;
    EXPECT_TRUE(Same(fa->depth, fb->depth)) << i;
    absl::StatusOr<SyntheticFrame> fo = other.Frame(i);
    ASSERT_TRUE(fo.ok());
    EXPECT_FALSE(Same(fa->image, fo->image)) << i;
  }
  // Consecutive frames differ (the camera moves).
  EXPECT_FALSE(Same(a.Frame(3)->labels, a.Frame(4)->labels));
}

TEST(SyntheticTest, FramesHaveTheRequestedGeometryAndValidGroundTruth) {
  SyntheticOptions options;
  options.num_frames = 40;
  options.width = 200;
  options.height = 120;
  options.difficulty = 1.0;
  const SyntheticSequence seq = Make(options);
  std::map<int, long> pixels;
  long total = 0;
  for (int i = 0; i < seq.num_frames(); i += 3) {
    absl::StatusOr<SyntheticFrame> frame = seq.Frame(i);
    ASSERT_TRUE(frame.ok());
    ASSERT_EQ(frame->image.size(), cv::Size(200, 120));
    ASSERT_EQ(frame->image.type(), CV_8UC3);
    ASSERT_EQ(frame->labels.type(), CV_8UC1);
    ASSERT_EQ(frame->depth.type(), CV_32FC1);
    for (int y = 0; y < 120; ++y) {
      for (int x = 0; x < 200; ++x) {
        const int id = frame->labels.at<std::uint8_t>(y, x);
        const float depth = frame->depth.at<float>(y, x);
        ASSERT_NE(Ontology::Rellis3d().Find(id), nullptr) << id;
        // Depth is 0 exactly on sky, positive and finite elsewhere.
        if (id == 7) {
          ASSERT_EQ(depth, 0.0f);
        } else {
          ASSERT_GT(depth, 0.0f);
          ASSERT_LT(depth, 100.0f);
        }
        ++pixels[id];
        ++total;
      }
    }
  }
  // RELLIS-like imbalance: grass, trees and sky dominate; rare classes are
  // present but small.
  const double common =
      static_cast<double>(pixels[3] + pixels[4] + pixels[7]) / total;
  EXPECT_GT(common, 0.5);
  EXPECT_GE(pixels.size(), 8u);
  for (int rare : {5, 8, 17, 27}) {
    EXPECT_LT(static_cast<double>(pixels[rare]) / total, 0.05) << rare;
  }
}

TEST(SyntheticTest, RareClassesAppearOverALongSequence) {
  SyntheticOptions options;
  options.num_frames = 300;
  options.width = 96;
  options.height = 64;
  options.difficulty = 0.8;
  const SyntheticSequence seq = Make(options);
  std::set<int> seen;
  for (int i = 0; i < seq.num_frames(); i += 5) {
    const cv::Mat labels = seq.Frame(i)->labels;
    for (int k = 0; k < labels.rows * labels.cols; ++k)
      seen.insert(labels.data[k]);
  }
  for (int id : {1, 3, 4, 7, 19, 34, 15, 18, 5, 27, 8, 17, 33, 31}) {
    EXPECT_TRUE(seen.count(id)) << Ontology::Rellis3d().Find(id)->name;
  }
}

TEST(SyntheticTest, RejectsBadOptions) {
  SyntheticOptions bad;
  bad.num_frames = 0;
  EXPECT_EQ(SyntheticSequence::Create(bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad = {};
  bad.width = 8;
  EXPECT_EQ(SyntheticSequence::Create(bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad = {};
  bad.difficulty = 1.5;
  EXPECT_EQ(SyntheticSequence::Create(bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  const SyntheticSequence seq = Make({});
  EXPECT_EQ(seq.Frame(-1).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(seq.Frame(60).status().code(), absl::StatusCode::kOutOfRange);
}

TEST(SyntheticTest, WritesFramesLabelsAndDepth) {
  transeg::testing::ScopedTempDir dir;
  SyntheticOptions options;
  options.num_frames = 3;
  options.width = 64;
  options.height = 48;
  const SyntheticSequence seq = Make(options);
  ASSERT_TRUE(WriteSyntheticSequence(seq, dir.path()).ok());
  const SyntheticFrame frame = *seq.Frame(2);
  const cv::Mat image = cv::imread((dir.path() / "images/00002.png").string());
  EXPECT_TRUE(Same(image, frame.image));
  absl::StatusOr<cv::Mat> labels =
      ReadLabelMap(dir.path() / "labels/00002.png", Ontology::Rellis3d());
  ASSERT_TRUE(labels.ok()) << labels.status();
  EXPECT_TRUE(Same(*labels, frame.labels));
  const cv::Mat depth = cv::imread((dir.path() / "depth/00002.png").string(),
                                   cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth.type(), CV_16UC1);
  const float metres = frame.depth.at<float>(47, 32);
  EXPECT_NEAR(depth.at<std::uint16_t>(47, 32), metres * 1000, 0.5);
}

}  // namespace
}  // namespace transeg::data
