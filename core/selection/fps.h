// File: core/selection/fps.h
//
// Automatic data selection (design.md §1.2, Hoyer et al. 2021): iterative
// farthest point sampling on frame descriptors Phi (eq. 2) and its
// uncertainty-weighted form (eq. 3 with the + sign):
//   pick = argmax_{i in R_U} [min_{j in R_A} ||Phi_i - Phi_j||_2 + lambda E(i)]
// Time O(N * k * d) at worst, memory O(N * d): a lazily updated min-distance
// array and a heap of candidates, never an N x N matrix. Ties go to the
// lowest index; results are identical for every thread count.
//
// Example (one sequence, 25 keyframes, pure diversity):
//   TRANSEG_ASSIGN_OR_RETURN(std::vector<Pick> picks,
//                            FarthestPointSampling(phi, {}, 25, {}));
#ifndef TRANSEG_CORE_SELECTION_FPS_H_
#define TRANSEG_CORE_SELECTION_FPS_H_

#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/nn/matrix.h"

namespace transeg::selection {

struct FpsOptions {
  // The frames already in R_A, in the order they were picked. When empty,
  // R_A starts with `first` alone (eq. 2's initial frame).
  std::vector<int> selected;
  // Row of the first pick when `selected` is empty (default: frame 0).
  int first = 0;
  // lambda_E of eq. 3 (>= 0); 0 is pure diversity (eq. 2). Hoyer: 1000.
  double lambda = 0.0;
  // Threads for the min-distance updates (results do not depend on it).
  int num_threads = 1;
};

// One frame moved into R_A.
struct Pick {
  // Row of the frame in the descriptor matrix.
  int index = 0;
  // min_{j in R_A} ||Phi_i - Phi_j||_2 at the time of the pick; 0 for a frame
  // that seeded R_A (the first pick, or one of FpsOptions::selected).
  double diversity = 0.0;
  // E(i), 0 without uncertainty.
  double uncertainty = 0.0;
  // The maximised score: diversity + lambda * uncertainty (0 for seeds).
  double score = 0.0;
};

// Grows R_A to `budget` frames. Returns every frame of R_A in pick order: the
// seeds first (FpsOptions::selected, or `first`), then the new picks.
// `descriptors` is [N, d], one row per frame; `uncertainty` is empty or holds
// N values E(i).
// Errors: INVALID_ARGUMENT, naming what, for an empty pool, budget < 1 or >
// N, fewer budget than seeds, NaN/Inf in descriptors or uncertainty (row and
// column named), an uncertainty size != N, a negative or non-finite lambda, a
// seed outside [0, N) or repeated. Thread-safe (no shared state).
absl::StatusOr<std::vector<Pick>> FarthestPointSampling(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    int budget, const FpsOptions& options);

// Stacks per-frame descriptors into [N, d].
// Errors: INVALID_ARGUMENT for no frames or a frame whose size differs from
// frame 0's (both sizes and the frame named).
absl::StatusOr<nn::RowMatrix> StackDescriptors(
    const std::vector<nn::Vector>& frames);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_FPS_H_
