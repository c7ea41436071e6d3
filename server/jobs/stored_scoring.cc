// File: server/jobs/stored_scoring.cc
#include "server/jobs/stored_scoring.h"

#include <initializer_list>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/eval/confusion_matrix.h"
#include "core/util/status_macros.h"

namespace transeg::server {
namespace {

// Prefixes `status` with the pair it concerns: pair 3 ("00003") prediction.
absl::Status AtPair(const absl::Status& status, const LabelPairs& pairs,
                    int index, const char* which) {
  return absl::Status(
      status.code(),
      absl::StrCat("pair ", index, " (\"", pairs.Name(index), "\")", which,
                   ": ", std::string(status.message())));
}

struct DecodedPair {
  cv::Mat prediction;
  cv::Mat ground_truth;
};

absl::StatusOr<DecodedPair> DecodePair(const LabelPairs& pairs, int index,
                                       const data::Ontology& ontology) {
  absl::StatusOr<cv::Mat> prediction =
      pairs.Decode(index, LabelPairs::Side::kPrediction, ontology);
  if (!prediction.ok()) {
    return AtPair(prediction.status(), pairs, index, " prediction");
  }
  absl::StatusOr<cv::Mat> ground_truth =
      pairs.Decode(index, LabelPairs::Side::kGroundTruth, ontology);
  if (!ground_truth.ok()) {
    return AtPair(ground_truth.status(), pairs, index, " ground truth");
  }
  return DecodedPair{*std::move(prediction), *std::move(ground_truth)};
}

absl::StatusOr<ScoreResult> ScoreMiou(const LabelPairs& pairs,
                                      const data::Ontology& ontology) {
  std::vector<int> ignore;
  for (const data::ClassInfo& c : ontology.classes()) {
    if (ontology.IsIgnored(c.id)) ignore.push_back(c.id);
  }
  eval::ConfusionMatrix matrix(ontology.max_id() + 1, ignore);
  for (int i = 0; i < pairs.size(); ++i) {
    TRANSEG_ASSIGN_OR_RETURN(DecodedPair pair, DecodePair(pairs, i, ontology));
    absl::Status added = matrix.Add(pair.ground_truth, pair.prediction);
    if (!added.ok()) return AtPair(added, pairs, i, "");
  }
  const eval::SegmentationScores scores = eval::ComputeScores(matrix);
  ScoreResult result;
  result.metric = ScoreMetric::kMiou;
  result.miou = scores.mean_iou;
  result.pixel_accuracy = scores.pixel_accuracy;
  for (const eval::ClassScore& c : scores.classes) {
    if (!c.present) continue;
    const data::ClassInfo* info = ontology.Find(c.id);
    result.per_class.push_back(
        {.id = c.id,
         .name = info != nullptr ? info->name : absl::StrCat("id_", c.id),
         .iou = c.iou,
         .gt_pixels = c.tp + c.fn});
  }
  result.frames = pairs.size();
  return result;
}

// The first and last pairs are not scored but still decoded and checked,
// so a bad map never passes unnoticed.
absl::StatusOr<ScoreResult> ScoreJf(const LabelPairs& pairs,
                                    const data::Ontology& ontology) {
  const int n = pairs.size();
  if (n < 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "J&F needs at least 3 pairs (the first and last are not scored), got ",
        n));
  }
  TRANSEG_ASSIGN_OR_RETURN(DecodedPair first, DecodePair(pairs, 0, ontology));
  absl::StatusOr<eval::SemiSupervisedSequence> sequence =
      eval::SemiSupervisedSequence::Create("pairs", first.ground_truth);
  if (!sequence.ok()) {
    return AtPair(sequence.status(), pairs, 0, " ground truth");
  }
  for (int i = 1; i + 1 < n; ++i) {
    TRANSEG_ASSIGN_OR_RETURN(DecodedPair pair, DecodePair(pairs, i, ontology));
    absl::Status added = sequence->AddFrame(pair.ground_truth, pair.prediction);
    if (!added.ok()) return AtPair(added, pairs, i, "");
  }
  TRANSEG_RETURN_IF_ERROR(DecodePair(pairs, n - 1, ontology).status());
  TRANSEG_ASSIGN_OR_RETURN(std::vector<eval::ObjectResult> objects,
                           sequence->Finish());
  ScoreResult result;
  result.metric = ScoreMetric::kJf;
  result.davis = eval::Summarise(objects);
  result.frames = n - 2;
  return result;
}

// A stored sequence's pairs: the PNGs of the masks, read before scoring.
class StoredPairs final : public LabelPairs {
 public:
  struct Pair {
    std::string name;
    std::string prediction;
    std::string ground_truth;
  };

  StoredPairs(cv::Size frame_size, std::vector<Pair> pairs)
      : frame_size_(frame_size), pairs_(std::move(pairs)) {}

  int size() const override { return static_cast<int>(pairs_.size()); }
  std::string Name(int i) const override { return pairs_[i].name; }
  absl::StatusOr<cv::Mat> Decode(
      int i, Side side, const data::Ontology& ontology) const override {
    const Pair& pair = pairs_[i];
    TRANSEG_ASSIGN_OR_RETURN(
        cv::Mat ids,
        data::DecodeLabelMap(
            side == Side::kPrediction ? pair.prediction : pair.ground_truth,
            ontology));
    if (ids.size() != frame_size_) {
      return absl::InvalidArgumentError(
          absl::StrCat("the png is ", ids.cols, "x", ids.rows,
                       " but the sequence's frames are ", frame_size_.width,
                       "x", frame_size_.height));
    }
    return ids;
  }

 private:
  const cv::Size frame_size_;
  const std::vector<Pair> pairs_;
};

}  // namespace

absl::StatusOr<ScoreResult> ScorePairs(const LabelPairs& pairs,
                                       const ScoreOptions& options) {
  if (pairs.size() == 0) {
    return absl::InvalidArgumentError("no pairs to score");
  }
  const bool jf = options.metric == ScoreMetric::kJf;
  const std::string name =
      options.ontology.empty() ? (jf ? "davis" : "rellis") : options.ontology;
  const data::Ontology* ontology = data::Ontology::FindBuiltin(name);
  if (ontology == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown ontology '", name,
                     "' (known: rellis, rellis-train, rugd, davis)"));
  }
  return jf ? ScoreJf(pairs, *ontology) : ScoreMiou(pairs, *ontology);
}

absl::StatusOr<ScoreResult> ScoreStoredSequence(const store::Store& store,
                                                const std::string& id,
                                                const ScoreOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(const store::SequenceInfo info,
                           store.GetSequence(id));
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<store::MaskRecord> predictions,
                           store.ListMasks(id, store::MaskKind::kPrediction));
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<store::MaskRecord> truths,
                           store.ListMasks(id, store::MaskKind::kGroundTruth));
  if (predictions.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "sequence ", id, " has no predictions: run Propagate first"));
  }
  if (truths.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", id,
                     " has no ground truth: submit masks of kind "
                     "MASK_KIND_GROUND_TRUTH first"));
  }
  std::map<int64_t, const store::MaskRecord*> truth_at;
  for (const store::MaskRecord& m : truths) truth_at[m.index] = &m;
  ScoreOptions scored = options;
  const bool given = !scored.ontology.empty();
  std::vector<StoredPairs::Pair> pairs;
  for (const store::MaskRecord& prediction : predictions) {
    auto it = truth_at.find(prediction.index);
    if (it == truth_at.end()) continue;
    const store::MaskRecord& truth = *it->second;
    // Without a named ontology all masks must agree on theirs.
    for (const store::MaskRecord* m : {&prediction, &truth}) {
      if (given) break;
      if (scored.ontology.empty()) scored.ontology = m->ontology;
      if (m->ontology != scored.ontology) {
        return absl::FailedPreconditionError(absl::StrCat(
            "sequence ", id, ": the masks name different ontologies (\"",
            scored.ontology, "\", and \"", m->ontology, "\" at frame ",
            m->index, " ", store::MaskKindName(m->kind),
            "); name one in the request"));
      }
    }
    StoredPairs::Pair pair;
    pair.name = absl::StrCat(prediction.index);
    TRANSEG_ASSIGN_OR_RETURN(
        pair.prediction, store.ReadMask(id, prediction.index, prediction.kind));
    TRANSEG_ASSIGN_OR_RETURN(pair.ground_truth,
                             store.ReadMask(id, truth.index, truth.kind));
    pairs.push_back(std::move(pair));
  }
  if (pairs.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", id, ": no frame has both a prediction (",
                     predictions.size(), " frames) and ground truth (",
                     truths.size(), " frames)"));
  }
  return ScorePairs(
      StoredPairs(cv::Size(info.width, info.height), std::move(pairs)), scored);
}

}  // namespace transeg::server
