// File: core/selection/propagation_keyframes.h
//
// Keyframes chosen for label propagation (design.md §4b, issue 19): the K
// frames of a sequence, and with them the batch boundaries, that minimise
// the predicted propagation error, by dynamic programming over the sequence
// (Vijayanarasimhan and Grauman, "Active frame selection for label
// propagation in videos", ECCV 2012). Eq. 2 / eq. 3 (fps.h) stay as the
// paper's strategies; this one is for video whose labels are propagated.
//
// Predicted error. Propagation carries labels frame to frame, so the error
// of frame t labelled from keyframe k grows with the path between them: the
// frames in between, and how much the image changes along the way. Each
// frame gets a position on a "propagation path"
//
//   P(0) = 0,  P(t) = P(t-1) + (1 - w) + w * d(t) / mean(d),
//   d(t) = ||Phi_t - Phi_{t-1}||_2,
//
// in units of frames (w = feature_weight; w = 0 is time alone). The error
// of a frame propagated from keyframe k is modelled as a variance that grows
// along the path, d = |P(t) - P(k)| (each step adds its own independent
// error), and a frame takes its labels from the keyframes of its batch:
//   - kBidirectional (PropagateSequence's kBidirectional): a frame between
//     keyframes k1 < t < k2 gets both maps fused with weights (k2 - t) /
//     (k2 - k1) and (t - k1) / (k2 - k1), the inverse-variance weights of
//     two estimates of variance d1 and d2, whose fusion has variance
//     d1 d2 / (d1 + d2); frames before the first or after the last keyframe
//     have one estimate, d. Unlike FPS's outliers, each keyframe sits
//     inside its batch, and the end batches are shorter (a third of an inner
//     batch on a steady path, where even spacing puts frame 0 and leaves the
//     end one-sided);
//   - kForward (PropagateSequence's kForward): the keyframe at or before
//     it, d; frames before the first keyframe from the first.
// The DP is exact for this cost: O(K N^2) time (a segment's cost in O(1) from
// prefix sums), O(K N) memory. For a fleet, the optimal cost
// of every budget 1..K comes out of the same DP, and AllocateBudget spends a
// global budget by marginal predicted gain.
#ifndef TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_
#define TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_

#include <vector>

#include "absl/status/statusor.h"
#include "core/nn/matrix.h"

namespace transeg::selection {

// Which keyframes label a frame (the propagation mode the picks are for).
enum class BatchAssignment {
  // Both keyframes around it, fused (bidirectional propagation).
  kBidirectional,
  // The keyframe at or before it (forward batches).
  kForward,
};

struct PropagationKeyframeOptions {
  // w of the file comment: the share of the path that is feature change
  // (the rest is time), in [0, 1].
  double feature_weight = 0.5;
  BatchAssignment assignment = BatchAssignment::kBidirectional;
};

struct PropagationKeyframes {
  // The chosen keyframes, ascending.
  std::vector<int> keyframes;
  // predicted_error[j - 1]: the least predicted error (sum over frames, in
  // path units) with j keyframes, j = 1..budget; the last is `keyframes`'.
  std::vector<double> predicted_error;
};

// P(t) of the file comment for descriptors [N, d] (one row per frame, in
// order). Errors: INVALID_ARGUMENT for no frames or w outside [0, 1].
absl::StatusOr<std::vector<double>> PropagationPath(
    const nn::RowMatrix& descriptors, double feature_weight);

// The `budget` keyframes of least predicted error (ties: the earliest
// frames), budget clipped to N. Errors: INVALID_ARGUMENT for budget < 1 and
// those of PropagationPath.
absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const nn::RowMatrix& descriptors, int budget,
    const PropagationKeyframeOptions& options);

// A global budget over sequences: `error_by_budget[s][j - 1]` is sequence
// s's least predicted error with j keyframes (PropagationKeyframes::
// predicted_error, given up to as many keyframes as s may get). Every
// sequence gets one keyframe, then each further keyframe goes to the
// sequence whose error it lowers most (greedy on marginal gain; optimal
// when each sequence's gains shrink, as k-median costs do). Returns the
// keyframes per sequence.
// Errors: INVALID_ARGUMENT for an empty list or one, a budget below the
// number of sequences, or above the keyframes the lists allow.
absl::StatusOr<std::vector<int>> AllocateBudget(
    const std::vector<std::vector<double>>& error_by_budget, int budget);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_
