// File: server/jobs/frame_selection.cc
#include "server/jobs/frame_selection.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/image.h"
#include "core/selection/descriptors.h"
#include "core/selection/fps.h"
#include "core/selection/propagation_keyframes.h"
#include "core/selection/sequence_selection.h"
#include "core/selection/student_soft_labels.h"
#include "core/selection/students.h"
#include "core/util/status_macros.h"
#include "server/models/model_directory.h"

namespace transeg::server {
namespace {

// One requested sequence as stored, and its part of R_A.
struct PoolSequence {
  std::string id;
  // Every stored frame, in index order; row r of the pool block is frames[r].
  std::vector<store::FrameRecord> frames;
  // Rows already in R_A: earlier rounds' picks in (round, rank) order, then
  // annotated frames in index order, except those picked by this round or
  // a later one (rerunning a round recomputes its picks, so a rerun with
  // the same store gives the same picks).
  std::vector<int> seeds;
  // Rows with an annotation mask, ascending, and their records.
  std::vector<int> annotated;
  std::map<int, store::MaskRecord> masks;
};

// Where descriptors (and the student's features) come from.
struct DescriptorSource {
  // The students' extractor; with the DEPTH source the builtin one.
  const features::FeatureExtractor* extractor = nullptr;
  // Set for the DEPTH source: the registry's sde network.
  const sde::DepthNetwork* depth = nullptr;
  // Set for ViT sources: the extractor over the registry's model.
  std::unique_ptr<features::FeatureExtractor> vit;
  selection::DescriptorOptions options;
};

absl::Status CheckRequest(const SelectionRequest& request) {
  if (request.sequence_ids.empty()) {
    return absl::InvalidArgumentError(
        "sequence_ids is empty: name at least "
        "one sequence to select from");
  }
  std::set<std::string> seen;
  for (const std::string& id : request.sequence_ids) {
    if (!seen.insert(id).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("sequence '", id, "' is named twice in sequence_ids"));
    }
  }
  const int per = request.budget_per_sequence;
  const int global = request.global_budget;
  if (per < 0 || global < 0 || (per > 0) == (global > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("give exactly one budget > 0: budget_per_sequence is ",
                     per, " and global_budget is ", global));
  }
  if (!std::isfinite(request.lambda) || request.lambda < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("lambda must be >= 0 (0: the default ",
                     kDefaultSelectionLambda, "); got ", request.lambda));
  }
  if (request.lambda != 0 &&
      request.strategy == SelectionRequest::Strategy::kPropagation) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lambda ", request.lambda,
        " is only used by strategy SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY; "
        "SELECTION_STRATEGY_PROPAGATION takes none"));
  }
  if (request.round < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("round must be >= 0; got ", request.round));
  }
  if (request.first_index < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("first_index must be >= 0; got ", request.first_index));
  }
  if (request.student.has_value() &&
      request.strategy != SelectionRequest::Strategy::kDiversityUncertainty) {
    return absl::InvalidArgumentError(
        absl::StrCat("student ", WireName(*request.student),
                     " is only used by strategy "
                     "SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY"));
  }
  if (!request.depth_model.empty() &&
      request.student != SelectionRequest::Student::kDepth) {
    return absl::InvalidArgumentError(
        absl::StrCat("depth_model '", request.depth_model,
                     "' is only used by student STUDENT_DEPTH"));
  }
  return absl::OkStatus();
}

// "(a, b)", or what to do when the server serves no sde model.
std::string SdeChoices(const ServedModels& models) {
  const std::vector<std::string> names = models.SdeNames();
  if (names.empty()) {
    return "(it serves none: add a version of kind \"sde\" to the model "
           "directory, docs/model-formats.md)";
  }
  return absl::StrCat("(", absl::StrJoin(names, ", "), ")");
}

// UNAVAILABLE while the server is still loading the models a `kind_name`
// source needs: the lists of served models are not known yet.
absl::Status StillLoading(const std::string& kind_name,
                          const ServedModels& models) {
  if (!models.loading()) return absl::OkStatus();
  return absl::UnavailableError(absl::StrCat(
      "descriptor source ", kind_name,
      " needs the server's models, which are still loading; retry later"));
}

absl::StatusOr<DescriptorSource> ResolveSource(const SelectionRequest& request,
                                               const ServedModels& models) {
  using Descriptors = SelectionRequest::Descriptors;
  DescriptorSource source;
  const std::string& model = request.model;
  const Descriptors kind = request.descriptors;
  const std::string kind_name = WireName(kind);
  switch (kind) {
    case Descriptors::kBuiltin:
      if (!ServedModels::IsBuiltin(model)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "model '", model,
            "' is only used by the VIT_CLS, VIT_PATCH_MEAN and DEPTH "
            "descriptor sources; the builtin source takes none"));
      }
      // Pooled patch statistics: the descriptor the selection-vs-random
      // benchmark measured (docs/benchmarks.md), richer than the 21-value
      // global mean.
      source.extractor = &models.builtin();
      source.options = {selection::DescriptorKind::kPooledPatches, 4, 8};
      return source;
    case Descriptors::kVitCls:
    case Descriptors::kVitPatchMean: {
      TRANSEG_RETURN_IF_ERROR(StillLoading(kind_name, models));
      if (ServedModels::IsBuiltin(model)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "descriptor source ", kind_name,
            " needs a ViT: set model to one of the server's models (",
            absl::StrJoin(models.Names(), ", "), ")"));
      }
      TRANSEG_ASSIGN_OR_RETURN(const ServedVit* vit, models.FindVit(model));
      TRANSEG_ASSIGN_OR_RETURN(
          source.vit,
          features::VitFeatureExtractor::FromBorrowedModel(vit->model.get()));
      source.extractor = source.vit.get();
      // The CLS token, or the patch tokens pooled to one cell (their mean).
      source.options =
          kind == Descriptors::kVitCls
              ? selection::DescriptorOptions{selection::DescriptorKind::kGlobal,
                                             1, 1}
              : selection::DescriptorOptions{
                    selection::DescriptorKind::kPooledPatches, 1, 1};
      return source;
    }
    case Descriptors::kDepth: {
      TRANSEG_RETURN_IF_ERROR(StillLoading(kind_name, models));
      if (ServedModels::IsBuiltin(model)) {
        const std::string why = absl::StrCat(
            "descriptor source ", kind_name,
            " needs a self-supervised depth network: set model to one of the "
            "server's sde models ",
            SdeChoices(models));
        // Nothing the client can name: the server's setup must change.
        return models.SdeNames().empty() ? absl::FailedPreconditionError(why)
                                         : absl::InvalidArgumentError(why);
      }
      TRANSEG_ASSIGN_OR_RETURN(const ServedSde* sde, models.FindSde(model));
      source.depth = sde->network.get();
      source.extractor = &models.builtin();
      // Hoyer's descriptor: the decoder features pooled to 4 x 8 cells.
      source.options = {selection::DescriptorKind::kDepthFeatures, 4, 8};
      return source;
    }
  }
  return absl::InternalError("unreachable: every descriptor source is handled");
}

// The teacher of STUDENT_DEPTH: depth_model, else the DEPTH source's model;
// null for the other students.
absl::StatusOr<const sde::DepthNetwork*> ResolveTeacher(
    const SelectionRequest& request, const ServedModels& models) {
  if (request.student != SelectionRequest::Student::kDepth) return nullptr;
  std::string name = request.depth_model;
  if (name.empty() &&
      request.descriptors == SelectionRequest::Descriptors::kDepth) {
    name = request.model;
  }
  if (name.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("student STUDENT_DEPTH needs a teacher depth network: set "
                     "depth_model to one of the server's sde models ",
                     SdeChoices(models)));
  }
  TRANSEG_ASSIGN_OR_RETURN(const ServedSde* sde, models.FindSde(name));
  return sde->network.get();
}

// The sequence's frames, earlier picks and annotations.
absl::StatusOr<PoolSequence> LoadSequence(const store::Store& store,
                                          const std::string& id, int round) {
  PoolSequence seq;
  seq.id = id;
  TRANSEG_ASSIGN_OR_RETURN(
      seq.frames, store.ListFrames(id, 0, std::numeric_limits<int64_t>::max()));
  std::map<int64_t, int> row_of;
  for (size_t r = 0; r < seq.frames.size(); ++r)
    row_of[seq.frames[r].index] = static_cast<int>(r);
  std::set<int> in_seeds;
  std::set<int64_t> picked_from_this_round_on;
  TRANSEG_ASSIGN_OR_RETURN(std::vector<store::PickRecord> picks,
                           store.ListPicks(id));
  for (const store::PickRecord& p : picks) {  // Ordered by round, rank.
    if (p.round >= round) {
      picked_from_this_round_on.insert(p.index);
      continue;
    }
    auto it = row_of.find(p.index);
    if (it != row_of.end() && in_seeds.insert(it->second).second) {
      seq.seeds.push_back(it->second);
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(std::vector<store::MaskRecord> masks,
                           store.ListMasks(id, store::MaskKind::kAnnotation));
  for (store::MaskRecord& m : masks) {  // Index order.
    auto it = row_of.find(m.index);
    if (it == row_of.end()) continue;
    seq.annotated.push_back(it->second);
    if (!picked_from_this_round_on.count(m.index) &&
        in_seeds.insert(it->second).second) {
      seq.seeds.push_back(it->second);
    }
    seq.masks[it->second] = std::move(m);
  }
  return seq;
}

absl::Status Cancelled() {
  return absl::CancelledError("selection cancelled by the client");
}

absl::StatusOr<cv::Mat> ReadDecoded(const store::Store& store,
                                    const store::FrameRecord& frame) {
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                           store.ReadFrame(frame.sequence_id, frame.index));
  absl::StatusOr<cv::Mat> bgr = io::DecodeImage(bytes);
  if (!bgr.ok()) {
    return absl::Status(
        bgr.status().code(),
        absl::StrCat("frame ", frame.sequence_id, "/", frame.index, ": ",
                     bgr.status().message()));
  }
  return bgr;
}

// E(i) of every frame of `seq`: the label-entropy student propagating the
// annotated masks (core/selection/student_soft_labels.h).
absl::StatusOr<std::vector<float>> LabelEntropy(
    const store::Store& store, const PoolSequence& seq,
    const features::FeatureExtractor& extractor,
    const std::function<bool()>& cancelled) {
  std::map<int, cv::Mat> labels;
  std::set<int> class_ids;
  for (int row : seq.annotated) {
    const store::MaskRecord& record = seq.masks.at(row);
    const data::Ontology* ontology =
        data::Ontology::FindBuiltin(record.ontology);
    if (ontology == nullptr) {
      return absl::FailedPreconditionError(
          absl::StrCat("mask of frame ", seq.id, "/", record.index,
                       " names unknown ontology '", record.ontology, "'"));
    }
    TRANSEG_ASSIGN_OR_RETURN(
        std::string png,
        store.ReadMask(seq.id, record.index, store::MaskKind::kAnnotation));
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat ids, data::DecodeLabelMap(png, *ontology));
    for (auto it = ids.begin<uint8_t>(); it != ids.end<uint8_t>(); ++it) {
      if (!ontology->IsIgnored(*it)) class_ids.insert(*it);
    }
    labels[row] = std::move(ids);
  }
  if (class_ids.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the annotated frames of sequence '", seq.id,
        "' hold no non-void class: nothing to propagate for uncertainty"));
  }
  selection::LabelEntropyStudent student(
      [&](absl::Span<const int> keyframes) {
        return selection::PropagateFromKeyframes(
            static_cast<int>(seq.frames.size()), keyframes,
            [&](int row) -> absl::StatusOr<features::FeatureMap> {
              if (cancelled()) return Cancelled();
              TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr,
                                       ReadDecoded(store, seq.frames[row]));
              return extractor.Extract(bgr);
            },
            [&](int row) -> absl::StatusOr<cv::Mat> { return labels.at(row); },
            std::vector<int>(class_ids.begin(), class_ids.end()), {});
      },
      selection::LabelUncertaintyMeasure::kEntropy);
  absl::StatusOr<std::vector<float>> e = student.TrainAndScore(seq.annotated);
  if (!e.ok()) {
    return absl::Status(e.status().code(),
                        absl::StrCat("uncertainty of sequence '", seq.id,
                                     "': ", e.status().message()));
  }
  return e;
}

// E(i) of every frame of `seq`: Hoyer's depth student (ridge regression
// from the extractor's patch features to the teacher's pseudo-depth on the
// same patch grid) trained on `labelled`, R_A's rows.
absl::StatusOr<std::vector<float>> DepthStudentError(
    const store::Store& store, const PoolSequence& seq,
    absl::Span<const int> labelled, const features::FeatureExtractor& extractor,
    const sde::DepthNetwork& teacher, const std::function<bool()>& cancelled) {
  std::vector<features::FeatureMap> features;
  std::vector<nn::Vector> targets;
  for (const store::FrameRecord& frame : seq.frames) {
    if (cancelled()) return Cancelled();
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr, ReadDecoded(store, frame));
    TRANSEG_ASSIGN_OR_RETURN(features::FeatureMap map, extractor.Extract(bgr));
    TRANSEG_ASSIGN_OR_RETURN(sde::DepthOutput depth, teacher.Run(bgr));
    TRANSEG_ASSIGN_OR_RETURN(
        nn::Vector target,
        selection::PseudoDepthTarget(depth.disparity, map.grid_h, map.grid_w));
    features.push_back(std::move(map));
    targets.push_back(std::move(target));
  }
  absl::StatusOr<std::vector<float>> e =
      [&]() -> absl::StatusOr<std::vector<float>> {
    TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<selection::DepthStudent> student,
                             selection::DepthStudent::Create(
                                 std::move(features), std::move(targets), {}));
    return student->TrainAndScore(labelled);
  }();
  if (!e.ok()) {
    return absl::Status(e.status().code(),
                        absl::StrCat("depth student of sequence '", seq.id,
                                     "': ", e.status().message()));
  }
  return e;
}

// Whether `row` was in the sequence's R_A before this round.
bool IsSeed(const PoolSequence& seq, int row) {
  return std::find(seq.seeds.begin(), seq.seeds.end(), row) != seq.seeds.end();
}

// Appends the new pick of row `row` of `seq`, whose batch is the one of
// `batches` it is the keyframe of, to `out`; rank is its position there.
void AddPick(const PoolSequence& seq, int row,
             const std::vector<selection::Batch>& batches, int round,
             const char* strategy, double diversity, double uncertainty,
             double score, FrameSelection& out) {
  store::PickRecord record;
  record.sequence_id = seq.id;
  record.index = seq.frames[row].index;
  record.round = round;
  record.rank = static_cast<int>(out.picks.size());
  record.diversity = diversity;
  record.uncertainty = uncertainty;
  record.score = score;
  record.strategy = strategy;
  for (const selection::Batch& b : batches) {
    if (b.keyframe != row) continue;
    // Rows to stored indices; the last batch runs past the last frame.
    record.batch.begin = seq.frames[b.begin].index;
    record.batch.end = b.end == static_cast<int>(seq.frames.size())
                           ? seq.frames.back().index + 1
                           : seq.frames[b.end].index;
  }
  out.picks.push_back(std::move(record));
  out.frames.push_back(seq.frames[row]);
}

// One sequence's predicted-error keyframes: `budget` new ones around its
// seeds, which stay keyframes; with `forced` >= 0 (first_index of a
// sequence without seeds) that row is one of the new ones.
absl::StatusOr<selection::PropagationKeyframes> PropagationKeyframesOf(
    const PoolSequence& seq, const nn::RowMatrix& phi, int forced, int budget) {
  selection::PropagationKeyframeOptions options;
  options.fixed_keyframes = seq.seeds;
  options.first_new = forced;
  absl::StatusOr<selection::PropagationKeyframes> keys =
      selection::SelectPropagationKeyframes(phi, budget, options);
  if (!keys.ok()) {
    return absl::Status(
        keys.status().code(),
        absl::StrCat("sequence '", seq.id, "': ", keys.status().message()));
  }
  return keys;
}

// SELECTION_STRATEGY_PROPAGATION over the pool: `descriptors` holds each
// sequence's rows (standardised on their own) one after another, `forced`
// each sequence's forced first row or -1. A per-sequence budget runs the
// DP on each sequence; a global one first asks each sequence's DP for its
// predicted error with each share up to a cap and splits the budget by
// AllocateBudget, then takes each sequence's keyframes for its share. The
// caps start at twice the even share and double where a share reaches its
// cap: a share below its cap never met it, so the split is the one
// uncapped lists give, without a DP of the whole budget per sequence.
// Picks come sequence after sequence, rows ascending. `cancelled` is
// polled between sequences.
absl::StatusOr<FrameSelection> SelectByPropagation(
    const std::vector<PoolSequence>& pool, const nn::RowMatrix& descriptors,
    const std::vector<int>& forced, const SelectionRequest& request,
    const std::function<bool()>& cancelled) {
  std::vector<nn::RowMatrix> blocks;
  int offset = 0;
  for (const PoolSequence& seq : pool) {
    const int length = static_cast<int>(seq.frames.size());
    blocks.push_back(descriptors.middleRows(offset, length));
    offset += length;
  }
  const size_t count = pool.size();
  std::vector<int> shares(count, request.budget_per_sequence);
  if (request.budget_per_sequence == 0) {
    const int even = (request.global_budget + static_cast<int>(count) - 1) /
                     static_cast<int>(count);
    std::vector<int> most(count), cap(count);
    // Every frame a keyframe already: base error 0, nothing to add.
    std::vector<double> base_error(count, 0.0);
    std::vector<std::vector<double>> error_by_budget(count);
    for (size_t t = 0; t < count; ++t) {
      const int free =
          static_cast<int>(pool[t].frames.size() - pool[t].seeds.size());
      most[t] = std::min(request.global_budget, free);
      cap[t] = std::min(most[t], 2 * even);
    }
    // The lists must allow the whole budget (the most do: it is checked
    // against the free frames).
    auto allowed = [&] {
      int sum = 0;
      for (int c : cap) sum += c;
      return sum;
    };
    while (allowed() < request.global_budget) {
      for (size_t t = 0; t < count; ++t) {
        cap[t] = std::min(most[t], 2 * cap[t]);
      }
    }
    for (bool grown = true; grown;) {
      for (size_t t = 0; t < count; ++t) {
        if (cap[t] == 0 ||
            static_cast<int>(error_by_budget[t].size()) == cap[t]) {
          continue;
        }
        if (cancelled()) return Cancelled();
        TRANSEG_ASSIGN_OR_RETURN(
            selection::PropagationKeyframes keys,
            PropagationKeyframesOf(pool[t], blocks[t], forced[t], cap[t]));
        base_error[t] = keys.fixed_error;
        error_by_budget[t] = std::move(keys.predicted_error);
      }
      TRANSEG_ASSIGN_OR_RETURN(
          shares, selection::AllocateBudget(base_error, error_by_budget,
                                            request.global_budget));
      grown = false;
      for (size_t t = 0; t < count; ++t) {
        if (shares[t] == cap[t] && cap[t] < most[t]) {
          cap[t] = std::min(most[t], 2 * cap[t]);
          grown = true;
        }
      }
    }
  }
  FrameSelection out;
  for (size_t t = 0; t < count; ++t) {
    if (shares[t] == 0) continue;
    if (cancelled()) return Cancelled();
    const PoolSequence& seq = pool[t];
    TRANSEG_ASSIGN_OR_RETURN(
        const selection::PropagationKeyframes keys,
        PropagationKeyframesOf(seq, blocks[t], forced[t], shares[t]));
    TRANSEG_ASSIGN_OR_RETURN(
        const std::vector<selection::Batch> batches,
        selection::SplitIntoBatches(static_cast<int>(seq.frames.size()),
                                    keys.keyframes));
    const double error = keys.predicted_error.empty()
                             ? keys.fixed_error
                             : keys.predicted_error.back();
    for (int row : keys.added) {
      AddPick(seq, row, batches, request.round, "propagation", 0.0, 0.0, error,
              out);
    }
  }
  return out;
}

}  // namespace

const char* WireName(SelectionRequest::Student student) {
  switch (student) {
    case SelectionRequest::Student::kLabelEntropy:
      return "STUDENT_LABEL_ENTROPY";
    case SelectionRequest::Student::kDepth:
      return "STUDENT_DEPTH";
  }
  return "STUDENT_UNSPECIFIED";
}

const char* WireName(SelectionRequest::Descriptors descriptors) {
  switch (descriptors) {
    case SelectionRequest::Descriptors::kBuiltin:
      return "DESCRIPTOR_SOURCE_BUILTIN";
    case SelectionRequest::Descriptors::kDepth:
      return "DESCRIPTOR_SOURCE_DEPTH";
    case SelectionRequest::Descriptors::kVitCls:
      return "DESCRIPTOR_SOURCE_VIT_CLS";
    case SelectionRequest::Descriptors::kVitPatchMean:
      return "DESCRIPTOR_SOURCE_VIT_PATCH_MEAN";
  }
  return "DESCRIPTOR_SOURCE_UNSPECIFIED";
}

absl::StatusOr<FrameSelection> SelectFramesFromStore(
    const store::Store& store, const ServedModels& models,
    const SelectionRequest& request, const std::function<bool()>& cancelled) {
  TRANSEG_RETURN_IF_ERROR(CheckRequest(request));
  TRANSEG_ASSIGN_OR_RETURN(DescriptorSource source,
                           ResolveSource(request, models));
  TRANSEG_ASSIGN_OR_RETURN(const sde::DepthNetwork* teacher,
                           ResolveTeacher(request, models));
  const bool propagation =
      request.strategy == SelectionRequest::Strategy::kPropagation;
  const bool uncertainty =
      request.strategy == SelectionRequest::Strategy::kDiversityUncertainty;
  // The label-entropy student needs masks; the depth student needs none.
  const bool label_entropy = uncertainty && teacher == nullptr;
  const bool per_sequence = request.budget_per_sequence > 0;
  std::vector<PoolSequence> pool;
  for (const std::string& id : request.sequence_ids) {
    TRANSEG_ASSIGN_OR_RETURN(PoolSequence seq,
                             LoadSequence(store, id, request.round));
    pool.push_back(std::move(seq));
  }

  // Budgets count new picks; core's count R_A, seeds included. A sequence
  // without seeds is seeded with its first pick, which is new.
  std::vector<std::vector<int>> fps_seeds;
  // PROPAGATION: the row first_index forces into a sequence's picks, or -1.
  std::vector<int> forced;
  int64_t free_total = 0;
  int64_t seeded_total = 0;
  int unseeded = 0;
  std::vector<int> budgets;
  for (const PoolSequence& seq : pool) {
    const int64_t free =
        static_cast<int64_t>(seq.frames.size()) - seq.seeds.size();
    if (per_sequence && request.budget_per_sequence > free) {
      return absl::InvalidArgumentError(absl::StrCat(
          "budget_per_sequence ", request.budget_per_sequence, " exceeds the ",
          free, " frames of sequence '", seq.id,
          "' not yet picked or annotated (", seq.frames.size(), " stored)"));
    }
    if (label_entropy && seq.annotated.empty()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "uncertainty needs annotated frames from an earlier round: sequence "
          "'",
          seq.id, "' has none (submit masks for its picks, or use DIVERSITY)"));
    }
    free_total += free;
    seeded_total += seq.seeds.size();
    budgets.push_back(static_cast<int>(seq.seeds.size()) +
                      request.budget_per_sequence);
    if (!seq.seeds.empty()) {
      fps_seeds.push_back(seq.seeds);
      forced.push_back(-1);
      continue;
    }
    ++unseeded;
    int first = 0;  // first_index 0 (unset): the first stored frame.
    if (request.first_index > 0) {
      auto it = std::find_if(seq.frames.begin(), seq.frames.end(),
                             [&](const store::FrameRecord& f) {
                               return f.index == request.first_index;
                             });
      if (it == seq.frames.end()) {
        return absl::OutOfRangeError(
            absl::StrCat("first_index ", request.first_index,
                         " is not a stored frame of sequence '", seq.id, "'"));
      }
      first = static_cast<int>(it - seq.frames.begin());
    }
    fps_seeds.push_back({first});
    forced.push_back(request.first_index > 0 ? first : -1);
  }
  if (!per_sequence) {
    if (request.global_budget > free_total) {
      return absl::InvalidArgumentError(absl::StrCat(
          "global_budget ", request.global_budget, " exceeds the ", free_total,
          " frames of the sequences not yet picked or annotated"));
    }
    if (request.global_budget < unseeded) {
      return absl::InvalidArgumentError(
          absl::StrCat("global_budget ", request.global_budget,
                       " is below one pick for each of the ", unseeded,
                       " sequences without earlier picks or masks"));
    }
  }

  // Phi of every frame, sequence after sequence, one decoded frame at a time.
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<selection::FrameDescriber> describer,
                           selection::CreateFrameDescriber(
                               source.options, source.depth, source.extractor));
  std::vector<nn::Vector> rows;
  std::vector<int> lengths;
  for (const PoolSequence& seq : pool) {
    lengths.push_back(static_cast<int>(seq.frames.size()));
    for (const store::FrameRecord& frame : seq.frames) {
      if (cancelled()) return Cancelled();
      TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr, ReadDecoded(store, frame));
      absl::StatusOr<nn::Vector> phi = describer->Describe(bgr);
      if (!phi.ok()) {
        return absl::Status(
            phi.status().code(),
            absl::StrCat("frame ", frame.sequence_id, "/", frame.index, ": ",
                         phi.status().message()));
      }
      rows.push_back(std::move(*phi));
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(nn::RowMatrix descriptors,
                           selection::StackDescriptors(rows));
  rows.clear();
  // Hoyer's standardisation over what one sampling compares: each sequence
  // on its own with per-sequence budgets (its picks then do not depend on
  // the other sequences of the request) and with PROPAGATION (each DP runs
  // on one sequence), the union with a global FPS budget.
  const int cells = describer->cells_per_channel();
  if (per_sequence || propagation) {
    int offset = 0;
    for (int length : lengths) {
      nn::RowMatrix block = descriptors.middleRows(offset, length);
      TRANSEG_RETURN_IF_ERROR(selection::StandardisePerChannel(cells, &block));
      descriptors.middleRows(offset, length) = block;
      offset += length;
    }
  } else {
    TRANSEG_RETURN_IF_ERROR(
        selection::StandardisePerChannel(cells, &descriptors));
  }

  if (propagation) {
    if (cancelled()) return Cancelled();
    return SelectByPropagation(pool, descriptors, forced, request, cancelled);
  }

  std::vector<float> e;
  if (uncertainty) {
    for (size_t t = 0; t < pool.size(); ++t) {
      // The depth student learns from R_A as the sampling starts from it:
      // the seeds, or the first pick of a sequence without any.
      TRANSEG_ASSIGN_OR_RETURN(
          std::vector<float> part,
          label_entropy
              ? LabelEntropy(store, pool[t], *source.extractor, cancelled)
              : DepthStudentError(store, pool[t], fps_seeds[t],
                                  *source.extractor, *teacher, cancelled));
      e.insert(e.end(), part.begin(), part.end());
    }
  }
  if (cancelled()) return Cancelled();

  selection::SequenceSelectionOptions options;
  options.seeds = fps_seeds;
  options.lambda = !uncertainty         ? 0.0
                   : request.lambda > 0 ? request.lambda
                                        : kDefaultSelectionLambda;
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<selection::SequenceSelection> selected,
      per_sequence ? selection::SelectPerSequence(descriptors, e, lengths,
                                                  budgets, options)
                   : selection::SelectGlobal(
                         descriptors, e, lengths,
                         static_cast<int>(seeded_total + request.global_budget),
                         options));

  // The new picks in the pool's pick order.
  struct NewPick {
    int pool_rank;
    size_t sequence;
    selection::Pick pick;
  };
  std::vector<NewPick> fresh;
  for (size_t t = 0; t < selected.size(); ++t) {
    const selection::SequenceSelection& s = selected[t];
    for (size_t k = 0; k < s.picks.size(); ++k) {
      if (!IsSeed(pool[t], s.picks[k].index))
        fresh.push_back({s.pool_rank[k], t, s.picks[k]});
    }
  }
  std::sort(fresh.begin(), fresh.end(), [](const NewPick& a, const NewPick& b) {
    return a.pool_rank < b.pool_rank;
  });
  FrameSelection out;
  for (const NewPick& n : fresh) {
    AddPick(pool[n.sequence], n.pick.index, selected[n.sequence].batches,
            request.round, uncertainty ? "diversity+uncertainty" : "diversity",
            n.pick.diversity, n.pick.uncertainty, n.pick.score, out);
  }
  return out;
}

}  // namespace transeg::server
