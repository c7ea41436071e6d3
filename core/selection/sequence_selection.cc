// File: core/selection/sequence_selection.cc
#include "core/selection/sequence_selection.h"

#include <algorithm>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/selection/frame_indices.h"
#include "core/util/status_macros.h"

namespace transeg::selection {
namespace {

// Row offset of each sequence; checks the lengths against the pool.
absl::StatusOr<std::vector<int>> Offsets(const nn::RowMatrix& descriptors,
                                         const std::vector<int>& lengths) {
  if (lengths.empty()) {
    return absl::InvalidArgumentError("selection: no sequences");
  }
  std::vector<int> offsets;
  int64_t total = 0;
  for (size_t t = 0; t < lengths.size(); ++t) {
    if (lengths[t] < 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "selection: sequence ", t, " has ", lengths[t], " frames"));
    }
    offsets.push_back(static_cast<int>(total));
    total += lengths[t];
  }
  if (total != descriptors.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "selection: sequence lengths add up to ", total,
        " frames but there are ", descriptors.rows(), " descriptors"));
  }
  return offsets;
}

absl::Status Prefix(absl::Status status, absl::string_view what) {
  return absl::Status(status.code(),
                      absl::StrCat(what, ": ", status.message()));
}

absl::Status CheckSeedCount(const SequenceSelectionOptions& options,
                            size_t sequences) {
  if (!options.seeds.empty() && options.seeds.size() != sequences) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection: seeds for ", options.seeds.size(),
                     " sequences but there are ", sequences));
  }
  return absl::OkStatus();
}

// The seeds of sequence t, empty when none were given.
const std::vector<int>& SeedsOf(const SequenceSelectionOptions& options,
                                size_t t) {
  static const std::vector<int>* const kNone = new std::vector<int>();
  return options.seeds.empty() ? *kNone : options.seeds[t];
}

}  // namespace

absl::StatusOr<std::vector<Batch>> SplitIntoBatches(
    int num_frames, std::vector<int> keyframes) {
  if (keyframes.empty()) {
    return absl::InvalidArgumentError("selection: no keyframes to split at");
  }
  TRANSEG_RETURN_IF_ERROR(
      SortDistinctFrames(keyframes, num_frames, "selection: keyframe"));
  std::vector<Batch> batches;
  for (size_t b = 0; b < keyframes.size(); ++b) {
    const int k = keyframes[b];
    const int begin = b == 0 ? 0 : k;
    const int end = b + 1 == keyframes.size() ? num_frames : keyframes[b + 1];
    batches.push_back(Batch{k, begin, end});
  }
  return batches;
}

absl::StatusOr<std::vector<SequenceSelection>> SelectPerSequence(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    const std::vector<int>& lengths, const std::vector<int>& budgets,
    const SequenceSelectionOptions& options) {
  if (budgets.size() != lengths.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection: ", budgets.size(), " budgets for ",
                     lengths.size(), " sequences"));
  }
  TRANSEG_ASSIGN_OR_RETURN(std::vector<int> offsets,
                           Offsets(descriptors, lengths));
  TRANSEG_RETURN_IF_ERROR(CheckSeedCount(options, lengths.size()));
  if (!uncertainty.empty() &&
      static_cast<int64_t>(uncertainty.size()) != descriptors.rows()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "selection: ", uncertainty.size(), " uncertainty values for ",
        descriptors.rows(), " frames"));
  }
  std::vector<SequenceSelection> out;
  int pool_rank = 0;
  for (size_t t = 0; t < lengths.size(); ++t) {
    // A copy of the sequence's rows: O(n_t * d), freed after its FPS.
    const nn::RowMatrix rows = descriptors.middleRows(offsets[t], lengths[t]);
    FpsOptions fps;
    fps.selected = SeedsOf(options, t);
    fps.first = options.first;
    fps.lambda = options.lambda;
    fps.num_threads = options.num_threads;
    absl::StatusOr<std::vector<Pick>> picks = FarthestPointSampling(
        rows,
        uncertainty.empty() ? uncertainty
                            : uncertainty.subspan(offsets[t], lengths[t]),
        budgets[t], fps);
    if (!picks.ok()) {
      return Prefix(picks.status(), absl::StrCat("sequence ", t));
    }
    std::vector<int> keys;
    for (const Pick& p : *picks) keys.push_back(p.index);
    TRANSEG_ASSIGN_OR_RETURN(std::vector<Batch> batches,
                             SplitIntoBatches(lengths[t], keys));
    std::vector<int> ranks(picks->size());
    for (int& r : ranks) r = pool_rank++;
    out.push_back(SequenceSelection{static_cast<int>(t), std::move(*picks),
                                    std::move(batches), std::move(ranks)});
  }
  return out;
}

absl::StatusOr<std::vector<SequenceSelection>> SelectGlobal(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    const std::vector<int>& lengths, int budget,
    const SequenceSelectionOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<int> offsets,
                           Offsets(descriptors, lengths));
  TRANSEG_RETURN_IF_ERROR(CheckSeedCount(options, lengths.size()));
  if (budget < static_cast<int>(lengths.size())) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection: global budget ", budget,
                     " is below one "
                     "keyframe for each of the ",
                     lengths.size(), " sequences"));
  }
  FpsOptions fps;
  fps.lambda = options.lambda;
  fps.num_threads = options.num_threads;
  for (size_t t = 0; t < lengths.size(); ++t) {
    const std::vector<int>& seeds = SeedsOf(options, t);
    if (!seeds.empty()) {
      for (int seed : seeds) {
        if (seed < 0 || seed >= lengths[t]) {
          return absl::InvalidArgumentError(
              absl::StrCat("selection: seed ", seed, " is outside sequence ", t,
                           " (", lengths[t], " frames)"));
        }
        fps.selected.push_back(offsets[t] + seed);
      }
      continue;
    }
    if (options.first < 0 || options.first >= lengths[t]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "selection: first pick ", options.first, " is outside sequence ", t,
          " (", lengths[t], " frames)"));
    }
    fps.selected.push_back(offsets[t] + options.first);
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<Pick> picks,
      FarthestPointSampling(descriptors, uncertainty, budget, fps));
  std::vector<SequenceSelection> out(lengths.size());
  for (size_t k = 0; k < picks.size(); ++k) {
    const Pick& p = picks[k];
    // The sequence holding row p.index: the last offset <= it.
    const int t = static_cast<int>(
        std::upper_bound(offsets.begin(), offsets.end(), p.index) -
        offsets.begin() - 1);
    Pick local = p;
    local.index -= offsets[t];
    out[t].picks.push_back(local);
    out[t].pool_rank.push_back(static_cast<int>(k));
  }
  for (size_t t = 0; t < lengths.size(); ++t) {
    out[t].sequence = static_cast<int>(t);
    std::vector<int> keys;
    for (const Pick& p : out[t].picks) keys.push_back(p.index);
    TRANSEG_ASSIGN_OR_RETURN(out[t].batches,
                             SplitIntoBatches(lengths[t], keys));
  }
  return out;
}

}  // namespace transeg::selection
