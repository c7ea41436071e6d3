// Score's store + core half (server/jobs/stored_scoring.h): pairs scored
// for mIoU and J&F, every refusal naming its pair, and a stored sequence on
// a real SQLite store scored as the pairs of its frames.
#include "server/jobs/stored_scoring.h"

#include <string>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/server/small_store.h"

namespace transeg::server {
namespace {

using ::testing::HasSubstr;

// Pairs held as id maps; an empty map does not decode.
class MatPairs final : public LabelPairs {
 public:
  struct Pair {
    std::string name;
    cv::Mat prediction;
    cv::Mat ground_truth;
  };
  explicit MatPairs(std::vector<Pair> pairs) : pairs_(std::move(pairs)) {}

  int size() const override { return static_cast<int>(pairs_.size()); }
  std::string Name(int i) const override { return pairs_[i].name; }
  absl::StatusOr<cv::Mat> Decode(
      int i, Side side, const data::Ontology& /*ontology*/) const override {
    const cv::Mat& ids = side == Side::kPrediction ? pairs_[i].prediction
                                                   : pairs_[i].ground_truth;
    if (ids.empty()) return absl::InvalidArgumentError("no map");
    return ids;
  }

 private:
  std::vector<Pair> pairs_;
};

// 8 x 6 ids: `left` in the left half, `right` in the right half.
cv::Mat Halves(int left, int right) {
  cv::Mat ids(6, 8, CV_8UC1, cv::Scalar(left));
  ids(cv::Rect(4, 0, 4, 6)).setTo(right);
  return ids;
}

TEST(StoredScoringTest, MiouIsOneConfusionMatrixOverAllPairs) {
  // Rellis: 3 grass, 4 tree. The prediction says grass everywhere.
  const MatPairs pairs(
      {{"a", Halves(3, 3), Halves(3, 4)}, {"b", Halves(3, 3), Halves(3, 4)}});
  absl::StatusOr<ScoreResult> result = ScorePairs(pairs, {});  // rellis
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->metric, ScoreMetric::kMiou);
  EXPECT_EQ(result->frames, 2);
  EXPECT_DOUBLE_EQ(result->pixel_accuracy, 0.5);
  EXPECT_DOUBLE_EQ(result->miou, (0.5 + 0.0) / 2);
  ASSERT_EQ(result->per_class.size(), 2u);
  EXPECT_EQ(result->per_class[0].id, 3);
  EXPECT_EQ(result->per_class[0].name, "grass");
  EXPECT_DOUBLE_EQ(result->per_class[0].iou, 0.5);
  EXPECT_EQ(result->per_class[0].gt_pixels, 2 * 24);
  EXPECT_EQ(result->per_class[1].name, "tree");
  EXPECT_DOUBLE_EQ(result->per_class[1].iou, 0.0);
}

TEST(StoredScoringTest, JfScoresAllButTheFirstAndLastPair) {
  std::vector<MatPairs::Pair> four;
  for (const char* name : {"0", "1", "2", "3"}) {
    four.push_back({name, Halves(0, 1), Halves(0, 1)});
  }
  absl::StatusOr<ScoreResult> result =
      ScorePairs(MatPairs(four), {.metric = ScoreMetric::kJf});  // davis
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->metric, ScoreMetric::kJf);
  EXPECT_EQ(result->frames, 2);
  EXPECT_DOUBLE_EQ(result->davis.j.mean, 1.0);
  EXPECT_DOUBLE_EQ(result->davis.j_and_f, 1.0);
  // The unscored last pair is still decoded.
  four.back().prediction = cv::Mat();
  absl::StatusOr<ScoreResult> bad =
      ScorePairs(MatPairs(four), {.metric = ScoreMetric::kJf});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("pair 3 (\"3\") prediction"));
}

TEST(StoredScoringTest, RefusalsNameThePairAndTheSide) {
  struct Case {
    const char* what;
    std::vector<MatPairs::Pair> pairs;
    ScoreOptions options;
    const char* message;
  };
  const Case cases[] = {
      {"no pairs", {}, {}, "no pairs to score"},
      {"unknown ontology",
       {{"a", Halves(3, 3), Halves(3, 3)}},
       {.ontology = "farm"},
       "unknown ontology 'farm'"},
      {"two pairs for J&F",
       {{"a", Halves(0, 1), Halves(0, 1)}, {"b", Halves(0, 1), Halves(0, 1)}},
       {.metric = ScoreMetric::kJf},
       "at least 3 pairs"},
      {"ground truth that does not decode",
       {{"a", Halves(3, 3), Halves(3, 3)}, {"b", Halves(3, 3), cv::Mat()}},
       {},
       "pair 1 (\"b\") ground truth: no map"},
      {"an id outside the ontology",
       {{"a", Halves(3, 200), Halves(3, 3)}},
       {},
       "pair 0 (\"a\"): predicted id 200"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<ScoreResult> result =
        ScorePairs(MatPairs(c.pairs), c.options);
    EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument)
        << c.what;
    EXPECT_THAT(result.status().message(), HasSubstr(c.message)) << c.what;
  }
}

class StoredSequenceScoringTest : public SmallStoreTest {
 protected:
  void PutMask(int64_t index, store::MaskKind kind, const cv::Mat& ids,
               const std::string& ontology = "rellis") {
    std::vector<uint8_t> png;
    ASSERT_TRUE(cv::imencode(".png", ids, png));
    store::MaskUpload mask;
    mask.sequence_id = "s";
    mask.index = index;
    mask.kind = kind;
    mask.png.assign(png.begin(), png.end());
    mask.ontology = ontology;
    mask.author = "test";
    ASSERT_TRUE(store_->PutMask(mask).ok());
  }
};

TEST_F(StoredSequenceScoringTest, FramesWithBothAreScoredAsPairs) {
  for (int i = 0; i < 4; ++i) {
    PutMask(i, store::MaskKind::kPrediction, Halves(3, 3));
  }
  for (int i = 1; i < 5; ++i) {
    PutMask(i, store::MaskKind::kGroundTruth, Halves(3, 4));
  }
  absl::StatusOr<ScoreResult> stored = ScoreStoredSequence(*store_, "s", {});
  ASSERT_TRUE(stored.ok()) << stored.status();
  // Frames 1, 2 and 3 hold both; scored as those pairs are.
  absl::StatusOr<ScoreResult> pairs =
      ScorePairs(MatPairs({{"1", Halves(3, 3), Halves(3, 4)},
                           {"2", Halves(3, 3), Halves(3, 4)},
                           {"3", Halves(3, 3), Halves(3, 4)}}),
                 {.ontology = "rellis"});
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  EXPECT_EQ(stored->frames, 3);
  EXPECT_DOUBLE_EQ(stored->miou, pairs->miou);
  EXPECT_DOUBLE_EQ(stored->pixel_accuracy, pairs->pixel_accuracy);
  ASSERT_EQ(stored->per_class.size(), pairs->per_class.size());
  for (size_t k = 0; k < pairs->per_class.size(); ++k) {
    EXPECT_EQ(stored->per_class[k].name, pairs->per_class[k].name);
    EXPECT_EQ(stored->per_class[k].gt_pixels, pairs->per_class[k].gt_pixels);
  }
  // J&F over the same three: one pair scored.
  absl::StatusOr<ScoreResult> jf =
      ScoreStoredSequence(*store_, "s", {.metric = ScoreMetric::kJf});
  ASSERT_TRUE(jf.ok()) << jf.status();
  EXPECT_EQ(jf->frames, 1);
}

TEST_F(StoredSequenceScoringTest, RefusalsSayWhatIsMissing) {
  EXPECT_EQ(ScoreStoredSequence(*store_, "nope", {}).status().code(),
            absl::StatusCode::kNotFound);
  absl::Status status = ScoreStoredSequence(*store_, "s", {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("no predictions"));
  PutMask(0, store::MaskKind::kPrediction, Halves(3, 3));
  status = ScoreStoredSequence(*store_, "s", {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("no ground truth"));
  PutMask(1, store::MaskKind::kGroundTruth, Halves(3, 3));
  status = ScoreStoredSequence(*store_, "s", {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("no frame has both"));
  // Two ontologies: refused unless the request names one.
  PutMask(1, store::MaskKind::kPrediction, Halves(3, 3));
  PutMask(0, store::MaskKind::kGroundTruth, Halves(3, 3), "rugd");
  status = ScoreStoredSequence(*store_, "s", {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("different ontologies"));
  absl::StatusOr<ScoreResult> named =
      ScoreStoredSequence(*store_, "s", {.ontology = "rellis"});
  ASSERT_TRUE(named.ok()) << named.status();
  EXPECT_EQ(named->frames, 2);
}

}  // namespace
}  // namespace transeg::server
