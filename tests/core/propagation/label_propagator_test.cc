// File: tests/core/propagation/label_propagator_test.cc
#include "core/propagation/label_propagator.h"

#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/propagation/dense_reference.h"

namespace transeg::propagation {
namespace {

using ::testing::HasSubstr;

features::FeatureMap RandomMap(std::mt19937& rng, int h, int w, int dim) {
  std::normal_distribution<float> normal;
  features::FeatureMap map;
  map.grid_h = h;
  map.grid_w = w;
  map.patch_size = 8;
  map.patches.resize(h * w, dim);
  for (Eigen::Index i = 0; i < map.patches.size(); ++i) {
    map.patches.data()[i] = normal(rng);
  }
  return map;
}

// Frames that drift slowly from the keyframe (so propagation is not noise):
// f_t = f_0 + 0.5 * noise_t, unnormalised as an extractor returns them.
std::vector<features::FeatureMap> DriftingSequence(int frames, int h, int w,
                                                   int dim) {
  std::mt19937 rng(11);
  std::vector<features::FeatureMap> seq = {RandomMap(rng, h, w, dim)};
  for (int t = 1; t < frames; ++t) {
    features::FeatureMap noise = RandomMap(rng, h, w, dim);
    noise.patches = seq[0].patches + 0.5f * noise.patches;
    seq.push_back(std::move(noise));
  }
  return seq;
}

TEST(LabelPropagatorTest, StreamEqualsDinoLoopWithDenseReference) {
  const int h = 12, w = 16, dim = 8, frames = 12;
  const std::vector<features::FeatureMap> seq =
      DriftingSequence(frames, h, w, dim);
  // Keyframe labels at 8x the grid (the original frame), three classes in
  // vertical bands, 255 void in one corner.
  cv::Mat labels(h * 8, w * 8, CV_8UC1);
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      labels.at<uint8_t>(y, x) =
          (x < 8 && y < 8) ? 255 : static_cast<uint8_t>((x / 40) * 5);
    }
  }
  const std::vector<int> ids = {0, 5, 10};
  PropagationOptions options;
  options.n_last_frames = 3;
  options.neighborhood = 4;
  options.num_threads = 2;
  auto prop = LabelPropagator::Create(options, ids);
  ASSERT_TRUE(prop.ok()) << prop.status();
  ASSERT_TRUE((*prop)->SetKeyframe(seq[0], labels).ok());

  // DINO's loop (dino.md §3) over the dense reference.
  ContextFrame key;
  key.features = L2NormalizeRows(seq[0].patches);
  key.soft = OneHot(ResizeLabelsNearest(labels, cv::Size(w, h)), ids);
  EXPECT_EQ(key.soft.row(0).sum(), 0.0f);  // void corner
  testing::DenseDinoLoop dino({&key}, h, w, options);
  for (int t = 1; t < frames; ++t) {
    const ContextFrame& current = dino.Step(L2NormalizeRows(seq[t].patches));

    auto out = (*prop)->Push(seq[t], labels.size());
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_LT((out->soft - current.soft).cwiseAbs().maxCoeff(), 1e-4f) << t;
    const cv::Mat expected =
        DecodeSoftLabels(current.soft, h, w, 8, labels.size(), ids, 1);
    const double agree = 1.0 - cv::countNonZero(out->labels != expected) /
                                   static_cast<double>(expected.total());
    EXPECT_GE(agree, 0.995) << t;
    EXPECT_GT(out->confidence, 0.0f);
    EXPECT_LE(out->confidence, 1.0f + 1e-6f);
    // Only keyframe classes appear (void is not a channel).
    for (int y = 0; y < out->labels.rows; ++y) {
      for (int x = 0; x < out->labels.cols; ++x) {
        const int v = out->labels.at<uint8_t>(y, x);
        ASSERT_TRUE(v == 0 || v == 5 || v == 10) << v;
      }
    }
  }
}

TEST(LabelPropagatorTest, NewKeyframeEmptiesTheQueue) {
  const std::vector<features::FeatureMap> seq = DriftingSequence(6, 6, 7, 4);
  cv::Mat labels(6, 7, CV_8UC1, cv::Scalar(1));
  labels.colRange(0, 3).setTo(2);
  PropagationOptions options;
  options.n_last_frames = 2;
  auto a = LabelPropagator::Create(options, {1, 2});
  auto b = LabelPropagator::Create(options, {1, 2});
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE((*a)->SetKeyframe(seq[0], labels).ok());
  for (int t = 1; t < 4; ++t) ASSERT_TRUE((*a)->PushSoft(seq[t]).ok());
  // Re-keyed: the next result equals a fresh propagator's.
  ASSERT_TRUE((*a)->SetKeyframe(seq[3], labels).ok());
  ASSERT_TRUE((*b)->SetKeyframe(seq[3], labels).ok());
  auto sa = (*a)->PushSoft(seq[5]);
  auto sb = (*b)->PushSoft(seq[5]);
  ASSERT_TRUE(sa.ok() && sb.ok());
  EXPECT_EQ((*sa - *sb).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(LabelPropagatorTest, ReferenceSetIsAlwaysInTheContext) {
  const int h = 9, w = 11, dim = 6, frames = 7;
  const std::vector<features::FeatureMap> seq =
      DriftingSequence(frames, h, w, dim);
  cv::Mat a(h, w, CV_8UC1, cv::Scalar(0)), b(h, w, CV_8UC1, cv::Scalar(0));
  a.colRange(0, 4).setTo(2);
  b.rowRange(0, 3).setTo(4);
  const std::vector<int> ids = {0, 2, 4};
  PropagationOptions options;
  options.n_last_frames = 2;
  options.neighborhood = 3;
  auto prop = LabelPropagator::Create(options, ids);
  ASSERT_TRUE(prop.ok());
  ASSERT_TRUE((*prop)->SetReferences({seq[0], seq[1]}, {a, b}).ok());
  ContextFrame ra, rb;
  ra.features = L2NormalizeRows(seq[0].patches);
  ra.soft = OneHot(a, ids);
  rb.features = L2NormalizeRows(seq[1].patches);
  rb.soft = OneHot(b, ids);
  testing::DenseDinoLoop dino({&ra, &rb}, h, w, options);
  for (int t = 2; t < frames; ++t) {
    const ContextFrame& current = dino.Step(L2NormalizeRows(seq[t].patches));
    auto soft = (*prop)->PushSoft(seq[t]);
    ASSERT_TRUE(soft.ok()) << soft.status();
    EXPECT_LT((*soft - current.soft).cwiseAbs().maxCoeff(), 1e-5f) << t;
  }
  EXPECT_THAT((*prop)->SetReferences({seq[0]}, {a, b}).message(),
              HasSubstr("same number"));
  features::FeatureMap other = seq[1];
  other.patches = nn::RowMatrix::Ones(h * w, dim + 1);
  EXPECT_THAT((*prop)->SetReferences({seq[0], other}, {a, b}).message(),
              HasSubstr("reference 1"));
}

TEST(LabelPropagatorTest, ReplacedKeyframeIsThisFramesContextOnly) {
  // A keyframe entry with the labels swapped replaces the keyframe for one
  // push: that frame's soft labels are the plain push's swapped (no FIFO
  // yet: n_last_frames 0), and the next plain push is unchanged.
  const std::vector<features::FeatureMap> seq = DriftingSequence(3, 6, 7, 4);
  cv::Mat labels(6, 7, CV_8UC1, cv::Scalar(1));
  labels.colRange(0, 3).setTo(2);
  PropagationOptions options;
  options.n_last_frames = 0;
  auto prop = LabelPropagator::Create(options, {1, 2});
  ASSERT_TRUE(prop.ok());
  ASSERT_TRUE((*prop)->SetKeyframe(seq[0], labels).ok());
  ContextFrame swapped = (*prop)->keyframe_context();
  swapped.soft = swapped.soft.rowwise().reverse().eval();
  auto plain = (*prop)->PushSoft(seq[1]);
  auto replaced = (*prop)->PushSoft(seq[1], &swapped);
  auto again = (*prop)->PushSoft(seq[1]);
  ASSERT_TRUE(plain.ok() && replaced.ok() && again.ok());
  EXPECT_LT((*replaced - plain->rowwise().reverse()).cwiseAbs().maxCoeff(),
            1e-6f);
  EXPECT_EQ((*again - *plain).cwiseAbs().maxCoeff(), 0.0f);
  ContextFrame narrow = swapped;
  narrow.soft = narrow.soft.leftCols(1).eval();
  EXPECT_THAT((*prop)->PushSoft(seq[1], &narrow).status().message(),
              HasSubstr("replacement keyframe"));
}

TEST(LabelPropagatorTest, RelabelledContextEntryIsWhatLaterFramesVoteFrom) {
  // Keyframe (seq[0]) all class 1; the next frame's FIFO entry relabelled
  // to class 2 everywhere. With the keyframe's weight out of reach (its
  // labels are all class 1 either way) the frame after votes class 2 from
  // that entry only where it beats the keyframe, so it differs from a
  // plain run, and equals the dense DINO loop whose FIFO holds the same
  // relabelled entry.
  const int h = 6, w = 7, dim = 4;
  const std::vector<features::FeatureMap> seq = DriftingSequence(4, h, w, dim);
  const cv::Mat labels(h, w, CV_8UC1, cv::Scalar(1));
  PropagationOptions options;
  options.n_last_frames = 2;
  options.neighborhood = 3;
  auto plain = LabelPropagator::Create(options, {1, 2});
  auto relabelled = LabelPropagator::Create(options, {1, 2});
  ASSERT_TRUE(plain.ok() && relabelled.ok());
  for (auto* prop : {&*plain, &*relabelled}) {
    ASSERT_TRUE((*prop)->SetKeyframe(seq[0], labels).ok());
  }
  EXPECT_EQ((*relabelled)->newest_context_labels(), nullptr);
  EXPECT_EQ((*relabelled)
                ->SetNewestContextLabels(nn::RowMatrix::Zero(h * w, 2))
                .code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE((*plain)->PushSoft(seq[1]).ok());
  auto first = (*relabelled)->PushSoft(seq[1]);
  ASSERT_TRUE(first.ok());
  ASSERT_NE((*relabelled)->newest_context_labels(), nullptr);
  EXPECT_EQ(
      (*(*relabelled)->newest_context_labels() - *first).cwiseAbs().maxCoeff(),
      0.0f);
  nn::RowMatrix class2 = nn::RowMatrix::Zero(h * w, 2);
  class2.col(1).setOnes();
  EXPECT_THAT((*relabelled)
                  ->SetNewestContextLabels(nn::RowMatrix::Zero(h * w, 3))
                  .message(),
              HasSubstr("differ from the entry"));
  ASSERT_TRUE((*relabelled)->SetNewestContextLabels(class2).ok());
  auto a = (*plain)->PushSoft(seq[2]);
  auto b = (*relabelled)->PushSoft(seq[2]);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->col(1).maxCoeff(), 0.0f);
  EXPECT_GT(b->col(1).maxCoeff(), 0.0f);
  ContextFrame key;
  key.features = L2NormalizeRows(seq[0].patches);
  key.soft = OneHot(labels, {1, 2});
  testing::DenseDinoLoop dino({&key}, h, w, options);
  dino.Step(L2NormalizeRows(seq[1].patches));
  dino.RelabelNewest(class2);
  const ContextFrame& expected = dino.Step(L2NormalizeRows(seq[2].patches));
  EXPECT_LT((*b - expected.soft).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(LabelPropagatorTest, Errors) {
  std::mt19937 rng(1);
  EXPECT_FALSE(LabelPropagator::Create({}, {}).ok());
  EXPECT_FALSE(LabelPropagator::Create({}, {3, 3}).ok());
  EXPECT_FALSE(LabelPropagator::Create({}, {256}).ok());
  auto prop = LabelPropagator::Create({}, {0, 1});
  ASSERT_TRUE(prop.ok());
  const features::FeatureMap map = RandomMap(rng, 4, 5, 3);
  EXPECT_EQ((*prop)->PushSoft(map).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE((*prop)->SetKeyframe(map, cv::Mat()).ok());
  ASSERT_TRUE(
      (*prop)->SetKeyframe(map, cv::Mat(4, 5, CV_8UC1, cv::Scalar(1))).ok());
  EXPECT_THAT((*prop)->PushSoft(RandomMap(rng, 5, 5, 3)).status().message(),
              HasSubstr("differ from the keyframe"));
}

TEST(PresentClassIdsTest, SkipsVoid) {
  cv::Mat grid = (cv::Mat_<uint8_t>(2, 2) << 3, 0, 255, 3);
  std::vector<bool> is_void(256, false);
  is_void[255] = true;
  EXPECT_EQ(PresentClassIds(grid, is_void), (std::vector<int>{0, 3}));
}

}  // namespace
}  // namespace transeg::propagation
