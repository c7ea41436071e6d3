// File: core/selection/fps.cc
//
// Farthest point sampling, eq. 2 and eq. 3 of design.md §1.2.
//
// Hoyer's label_selection.py builds the N x N distance matrix; we keep only
// min_sq[i] = min_{j in R_A} ||Phi_i - Phi_j||^2 and update it with each new
// pick p: min_sq[i] = min(min_sq[i], ||Phi_i - Phi_p||^2). That is O(N * d)
// per pick and O(N) extra memory.
//
// Most of those N distances cannot change the minimum: with a(i) the pick
// nearest to i, the triangle inequality gives ||Phi_i - Phi_p|| >=
// ||Phi_a - Phi_p|| - ||Phi_i - Phi_a||, so when ||Phi_a - Phi_p|| >= 2 *
// ||Phi_i - Phi_a|| the new pick is no closer and row i need not be read. The
// pick-to-pick distances cost O(k * d) per pick. A small relative slack keeps
// the skip exact under float rounding, so the min-distance array, and hence
// every pick, is the same as without the skip.
#include "core/selection/fps.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/nn/parallel.h"

namespace transeg::selection {
namespace {

// Skip row i only when ||a - p||^2 > 4 * min_sq[i] * (1 + kSkipSlack): far
// above float rounding of d-term sums, far below any useful margin.
constexpr float kSkipSlack = 1e-3f;

absl::Status CheckInputs(const nn::RowMatrix& descriptors,
                         absl::Span<const float> uncertainty, int budget,
                         const FpsOptions& options) {
  const int64_t n = descriptors.rows();
  if (n == 0 || descriptors.cols() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection: empty descriptor pool (", n, " frames x ",
                     descriptors.cols(), " dims)"));
  }
  if (budget < 1 || budget > n) {
    return absl::InvalidArgumentError(absl::StrCat(
        "selection: budget ", budget, " is outside 1..pool size ", n));
  }
  for (int64_t r = 0; r < n; ++r) {
    for (int64_t c = 0; c < descriptors.cols(); ++c) {
      if (!std::isfinite(descriptors(r, c))) {
        return absl::InvalidArgumentError(absl::StrCat(
            "selection: descriptor of frame ", r, " has a non-finite value (",
            std::to_string(descriptors(r, c)), ") at dimension ", c));
      }
    }
  }
  if (!uncertainty.empty()) {
    if (static_cast<int64_t>(uncertainty.size()) != n) {
      return absl::InvalidArgumentError(
          absl::StrCat("selection: ", uncertainty.size(),
                       " uncertainty values for ", n, " frames"));
    }
    for (size_t i = 0; i < uncertainty.size(); ++i) {
      if (!std::isfinite(uncertainty[i])) {
        return absl::InvalidArgumentError(absl::StrCat(
            "selection: uncertainty of frame ", i, " is not finite (",
            std::to_string(uncertainty[i]), ")"));
      }
    }
  }
  if (!std::isfinite(options.lambda) || options.lambda < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection: lambda must be finite and >= 0, got ",
                     std::to_string(options.lambda)));
  }
  if (options.selected.empty()) {
    if (options.first < 0 || options.first >= n) {
      return absl::InvalidArgumentError(absl::StrCat(
          "selection: first pick ", options.first, " is outside 0..", n - 1));
    }
  } else {
    if (static_cast<int64_t>(options.selected.size()) > budget) {
      return absl::InvalidArgumentError(
          absl::StrCat("selection: ", options.selected.size(),
                       " frames already selected exceed the budget ", budget));
    }
    std::vector<bool> seen(n, false);
    for (int s : options.selected) {
      if (s < 0 || s >= n) {
        return absl::InvalidArgumentError(absl::StrCat(
            "selection: selected frame ", s, " is outside 0..", n - 1));
      }
      if (seen[s]) {
        return absl::InvalidArgumentError(
            absl::StrCat("selection: frame ", s, " is selected twice"));
      }
      seen[s] = true;
    }
  }
  return absl::OkStatus();
}

// The best candidate so far: the higher score wins, equal scores go to the
// lower index, so merging chunk results in any order gives the same answer.
struct Best {
  double score = -std::numeric_limits<double>::infinity();
  int64_t index = -1;
  void Offer(double s, int64_t i) {
    if (index < 0 || s > score || (s == score && i < index)) {
      score = s;
      index = i;
    }
  }
};

}  // namespace

absl::StatusOr<std::vector<Pick>> FarthestPointSampling(
    const nn::RowMatrix& descriptors, absl::Span<const float> uncertainty,
    int budget, const FpsOptions& options) {
  if (absl::Status s = CheckInputs(descriptors, uncertainty, budget, options);
      !s.ok()) {
    return s;
  }
  const int64_t n = descriptors.rows();
  const std::vector<int> seeds = options.selected.empty()
                                     ? std::vector<int>{options.first}
                                     : options.selected;
  auto uncertainty_of = [&](int64_t i) -> double {
    return uncertainty.empty() ? 0.0 : uncertainty[i];
  };

  std::vector<float> min_sq(n, std::numeric_limits<float>::infinity());
  std::vector<int> nearest(n, -1);  // Position in `picks` of a(i).
  std::vector<uint8_t> in_set(n, 0);
  std::vector<Pick> picks;
  picks.reserve(budget);
  // pick_sq[a] = ||Phi_{picks[a]} - Phi_p||^2 for the pick p being added.
  std::vector<float> pick_sq;
  pick_sq.reserve(budget);

  // Adds row p to R_A, updates min_sq and returns the next argmax of eq. 3
  // (index -1 when every frame is in R_A).
  auto add_and_find_next = [&](int64_t p) -> Best {
    const int position = static_cast<int>(picks.size()) - 1;
    const auto phi_p = descriptors.row(p);
    pick_sq.resize(position);
    for (int a = 0; a < position; ++a) {
      pick_sq[a] = (descriptors.row(picks[a].index) - phi_p).squaredNorm();
    }
    in_set[p] = 1;
    min_sq[p] = 0.0f;
    nearest[p] = position;
    Best best;
    std::mutex best_mutex;
    nn::ParallelFor(
        n, options.num_threads, 4096, [&](int64_t begin, int64_t end) {
          Best local;
          for (int64_t i = begin; i < end; ++i) {
            if (in_set[i]) continue;
            const float m = min_sq[i];
            const int a = nearest[i];
            if (a < 0 || !(pick_sq[a] > 4.0f * m * (1.0f + kSkipSlack))) {
              const float d = (descriptors.row(i) - phi_p).squaredNorm();
              if (d < m) {
                min_sq[i] = d;
                nearest[i] = position;
              }
            }
            local.Offer(std::sqrt(static_cast<double>(min_sq[i])) +
                            options.lambda * uncertainty_of(i),
                        i);
          }
          if (local.index >= 0) {
            std::lock_guard<std::mutex> lock(best_mutex);
            best.Offer(local.score, local.index);
          }
        });
    return best;
  };

  Best next;
  for (int s : seeds) {
    picks.push_back(Pick{s, 0.0, uncertainty_of(s), 0.0});
    next = add_and_find_next(s);
  }
  while (static_cast<int>(picks.size()) < budget) {
    const int64_t i = next.index;  // Valid: budget <= N leaves a candidate.
    const double diversity = std::sqrt(static_cast<double>(min_sq[i]));
    picks.push_back(
        Pick{static_cast<int>(i), diversity, uncertainty_of(i), next.score});
    if (static_cast<int>(picks.size()) < budget) next = add_and_find_next(i);
  }
  return picks;
}

absl::StatusOr<nn::RowMatrix> StackDescriptors(
    const std::vector<nn::Vector>& frames) {
  if (frames.empty()) {
    return absl::InvalidArgumentError("selection: no frame descriptors");
  }
  const int64_t d = frames[0].size();
  nn::RowMatrix out(static_cast<int64_t>(frames.size()), d);
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].size() != d) {
      return absl::InvalidArgumentError(
          absl::StrCat("selection: descriptor of frame ", i, " has ",
                       frames[i].size(), " dims but frame 0 has ", d));
    }
    out.row(static_cast<int64_t>(i)) = frames[i].transpose();
  }
  return out;
}

}  // namespace transeg::selection
