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
//
// Later rounds: frames that are keyframes already (picked in earlier rounds,
// or annotated) are `fixed_keyframes`. They stay keyframes, cost nothing
// from the budget, and the DP chooses the new ones optimally around them:
// the same recursion over keyframes in frame order, where a fixed frame is
// a state every path must pass through (no step jumps over one), so the
// result is the least predicted error of fixed + new over every choice of
// the new frames.
// A later round may also weigh each frame by what the last propagation
// measured (frame_weights from DisagreementWeights). Measured on issue 19's
// 21 rows (docs/benchmarks.md "later rounds where the passes disagree"):
// +0.001 over the plain later round, so SelectFrames keeps the plain one.
#ifndef TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_
#define TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_

#include <optional>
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
  // Frames that are keyframes already (any order, no repeats, each in
  // [0, N)): kept, not counted in the budget, never chosen again.
  std::vector<int> fixed_keyframes = {};
  // When >= 0: a frame (not fixed) that must be one of the new keyframes,
  // counted in the budget (a caller's chosen first pick); the others are
  // chosen optimally around it.
  int first_new = -1;
  // Empty (every frame weighs 1), or one weight per frame, each finite and
  // >= 0: frame t's predicted error is multiplied by frame_weights[t]. Later
  // rounds pass DisagreementWeights, which calibrate the model to what the
  // last propagation measured.
  std::vector<double> frame_weights = {};
};

struct PropagationKeyframes {
  // Every keyframe, the fixed ones and the chosen ones, ascending.
  std::vector<int> keyframes;
  // The new keyframes alone (first_new among them), ascending; `keyframes`
  // without the fixed ones.
  std::vector<int> added;
  // predicted_error[j - 1]: the least predicted error (sum over frames, in
  // path units) with the fixed keyframes and j new ones (first_new one of
  // them), j = 1..budget (the budget clipped to the frames that are not
  // fixed); the last is `keyframes`'.
  std::vector<double> predicted_error;
  // The predicted error of the fixed keyframes alone; infinity when there
  // are none.
  double fixed_error = 0.0;
};

// d(t) of the file comment for descriptors [N, d] (one row per frame, in
// order): N steps, the first 0.
std::vector<double> DescriptorSteps(const nn::RowMatrix& descriptors);

// P(t) of the file comment from the steps d(t) (N of them, d(0) unused).
// Errors: INVALID_ARGUMENT for no frames, w outside [0, 1] or a step that is
// negative or not finite.
absl::StatusOr<std::vector<double>> PropagationPath(
    const std::vector<double>& steps, double feature_weight);
// The same for descriptors: PropagationPath(DescriptorSteps(descriptors), w).
absl::StatusOr<std::vector<double>> PropagationPath(
    const nn::RowMatrix& descriptors, double feature_weight);

// The `budget` new keyframes of least predicted error together with
// options.fixed_keyframes (ties: the earliest frames), budget clipped to the
// frames that are not fixed. Budget 0 is allowed with fixed keyframes (the
// result is theirs alone).
// Errors: INVALID_ARGUMENT for a negative budget, budget 0 without fixed
// keyframes or with first_new, a fixed keyframe or first_new outside
// [0, N), a repeated fixed keyframe, first_new among them, frame weights
// of another count than the frames or not finite and >= 0, and those of
// PropagationPath.
absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const nn::RowMatrix& descriptors, int budget,
    const PropagationKeyframeOptions& options);
// The same on steps d(t) of another measure of change (PropagationPath).
absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const std::vector<double>& steps, int budget,
    const PropagationKeyframeOptions& options);

// Later rounds, where the passes of the last propagation disagree (issue 19:
// "insert where the bidirectional passes disagree most"). `keyframes` were
// propagated bidirectionally and `disagreement[t]` (in [0, 1]) is
// propagation::PassDisagreement of frame t, set for the frames between two
// keyframes (SequenceFrame::disagreement) and unset for the others. The
// model's error of frame t with those keyframes is v(t) (the file comment's
// variance, options' feature weight and assignment); the disagreement
// measures it, so the weight that calibrates the model frame by frame is
// w(t) = D(t) / v(t), divided by the pooled ratio sum D / sum v over the
// measured frames so that the frames with no measurement (before the first
// keyframe, after the last) keep weight 1, the model as it is. With
// options.frame_weights = w the DP then predicts each new keyframe's gain
// as w(t) (v(t) - v'(t)) summed over the frames it relabels: large where
// the passes disagreed, nothing where they agreed. All weights are 1 when
// nothing was measured or the passes agree everywhere.
// Errors: INVALID_ARGUMENT when disagreement has another size than steps,
// for no keyframes, one outside [0, N) or repeated, a disagreement outside
// [0, 1], and those of PropagationPath.
absl::StatusOr<std::vector<double>> DisagreementWeights(
    const std::vector<double>& steps, const std::vector<int>& keyframes,
    const std::vector<std::optional<double>>& disagreement,
    const PropagationKeyframeOptions& options);

// The baseline every strategy is measured against: `k` evenly spaced
// keyframes of `n` frames, i * n / k for i = 0..k-1 (frame 0 first),
// ascending; k is clipped to [0, n].
std::vector<int> UniformKeyframes(int n, int k);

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

// The same for sequences that may have keyframes already: `base_error[s]`
// is sequence s's predicted error with no new keyframe
// (PropagationKeyframes::fixed_error; infinity when it has no keyframe) and
// `error_by_budget[s][j - 1]` with j new ones. A sequence with a finite
// base error may get no new keyframe, one with an infinite base error gets
// at least one; each keyframe beyond that goes by marginal gain as above.
// Returns the new keyframes per sequence.
// Errors: INVALID_ARGUMENT when the two lists differ in length, for no
// sequences, an empty error list with an infinite base error, a budget
// below the number of sequences with an infinite base error, or above the
// keyframes the lists allow.
absl::StatusOr<std::vector<int>> AllocateBudget(
    const std::vector<double>& base_error,
    const std::vector<std::vector<double>>& error_by_budget, int budget);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_PROPAGATION_KEYFRAMES_H_
