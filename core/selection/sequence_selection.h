// File: core/selection/sequence_selection.h
//
// Keyframe selection over a pool made of several video sequences (design.md
// §1.2 "per sequence"): either n_t frames per sequence, each sequence on its
// own, or one global budget over the union. The sorted picks of a sequence
// split it into batches, one per keyframe, which label propagation works
// through (design.md §1.3).
#ifndef TRANSEG_CORE_SELECTION_SEQUENCE_SELECTION_H_
#define TRANSEG_CORE_SELECTION_SEQUENCE_SELECTION_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/nn/matrix.h"
#include "core/selection/fps.h"

namespace transeg::selection {

// Frames [begin, end) of a sequence whose labels come from `keyframe`
// (begin <= keyframe < end). Indices are local to the sequence.
struct Batch {
  int keyframe = 0;
  int begin = 0;
  int end = 0;
};

struct SequenceSelection {
  // Position of the sequence in the pool.
  int sequence = 0;
  // Picks in pick order; Pick::index is local to the sequence.
  std::vector<Pick> picks;
  // One batch per keyframe, in frame order, covering 0..length-1.
  std::vector<Batch> batches;
  // pool_rank[k]: position of picks[k] in the pool's pick order (0-based
  // over all sequences): SelectGlobal's single FPS order; for
  // SelectPerSequence, sequence after sequence.
  std::vector<int> pool_rank;
};

struct SequenceSelectionOptions {
  // Local index of each sequence's first pick (default frame 0), for the
  // sequences without seeds.
  int first = 0;
  // Empty, or one list per sequence: the local rows already in R_A (frames
  // picked in earlier rounds or annotated), in the order they were picked.
  // A sequence with seeds starts from them instead of `first`; they come
  // first in its picks, with zero scores, and budgets count them.
  std::vector<std::vector<int>> seeds = {};
  // lambda_E of eq. 3 (>= 0).
  double lambda = 0.0;
  // Threads for the min-distance updates.
  int num_threads = 1;
};

// Splits frames 0..num_frames-1 at the sorted keyframes: batch b runs from
// keyframe b to the frame before keyframe b + 1; frames before the first
// keyframe join the first batch, frames after the last join the last.
// Errors: INVALID_ARGUMENT for no keyframes, one outside [0, num_frames) or
// a repeated one.
absl::StatusOr<std::vector<Batch>> SplitIntoBatches(int num_frames,
                                                    std::vector<int> keyframes);

// FPS inside each sequence with its own budget n_t. `descriptors` holds the
// sequences' frames one after another (lengths[t] rows each); `uncertainty`
// is empty or one value per row.
// Errors: INVALID_ARGUMENT when lengths and budgets differ in size, seeds
// are given for another number of sequences, a length is < 1, the lengths
// do not add up to the rows, and those of FarthestPointSampling (messages
// name the sequence).
absl::StatusOr<std::vector<SequenceSelection>> SelectPerSequence(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    const std::vector<int>& lengths, const std::vector<int>& budgets,
    const SequenceSelectionOptions& options);

// One FPS over the whole pool with a global budget: R_A starts with the
// seeds of every sequence, or its first pick when it has none (so every
// frame has a keyframe in its own sequence), then grows by eq. 3 over all
// rows until `budget` (seeds included).
// Errors: INVALID_ARGUMENT for a budget below the number of sequences, and
// those of SelectPerSequence and FarthestPointSampling.
absl::StatusOr<std::vector<SequenceSelection>> SelectGlobal(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    const std::vector<int>& lengths, int budget,
    const SequenceSelectionOptions& options);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_SEQUENCE_SELECTION_H_
