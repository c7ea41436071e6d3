// File: core/selection/propagation_keyframes.cc
#include "core/selection/propagation_keyframes.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"

namespace transeg::selection {
namespace {

// Sums of |P(t) - P(k)| over frame ranges in O(1) / O(log N).
class PathCosts {
 public:
  explicit PathCosts(std::vector<double> path) : path_(std::move(path)) {
    prefix_.assign(path_.size() + 1, 0.0);
    squares_.assign(path_.size() + 1, 0.0);
    for (size_t t = 0; t < path_.size(); ++t) {
      prefix_[t + 1] = prefix_[t] + path_[t];
      squares_[t + 1] = squares_[t] + path_[t] * path_[t];
    }
  }
  int size() const { return static_cast<int>(path_.size()); }

  // Frames [a, b) labelled from a keyframe k <= a: sum P(t) - P(k).
  double After(int k, int a, int b) const {
    if (a >= b) return 0.0;
    return (prefix_[b] - prefix_[a]) - (b - a) * path_[k];
  }
  // Frames [a, b) labelled from a keyframe k >= b: sum P(k) - P(t).
  double Before(int k, int a, int b) const {
    if (a >= b) return 0.0;
    return (b - a) * path_[k] - (prefix_[b] - prefix_[a]);
  }
  // Frames strictly between keyframes k1 < k2.
  double Between(int k1, int k2, BatchAssignment assignment) const {
    if (assignment == BatchAssignment::kForward) {
      return After(k1, k1 + 1, k2);
    }
    // Sum of (x - a)(b - x) / (b - a) over the frames' x = P(t), from the
    // sums of x and x^2.
    const double a = path_[k1];
    const double b = path_[k2];
    if (b <= a) return 0.0;
    const int n = k2 - k1 - 1;
    const double s1 = prefix_[k2] - prefix_[k1 + 1];
    const double s2 = squares_[k2] - squares_[k1 + 1];
    return (-s2 + (a + b) * s1 - n * a * b) / (b - a);
  }

 private:
  std::vector<double> path_;
  std::vector<double> prefix_;
  std::vector<double> squares_;
};

}  // namespace

absl::StatusOr<std::vector<double>> PropagationPath(
    const nn::RowMatrix& descriptors, double feature_weight) {
  const Eigen::Index n = descriptors.rows();
  if (n < 1) return absl::InvalidArgumentError("keyframes: no frames");
  if (!(feature_weight >= 0.0 && feature_weight <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "keyframes: feature weight ", feature_weight, " must be in [0, 1]"));
  }
  std::vector<double> step(n, 0.0);
  double total = 0.0;
  for (Eigen::Index t = 1; t < n; ++t) {
    step[t] = (descriptors.row(t) - descriptors.row(t - 1)).norm();
    total += step[t];
  }
  const double mean = n > 1 ? total / (n - 1) : 0.0;
  std::vector<double> path(n, 0.0);
  for (Eigen::Index t = 1; t < n; ++t) {
    const double change = mean > 0.0 ? step[t] / mean : 1.0;
    path[t] = path[t - 1] + (1.0 - feature_weight) + feature_weight * change;
  }
  return path;
}

absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const nn::RowMatrix& descriptors, int budget,
    const PropagationKeyframeOptions& options) {
  if (budget < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes: budget ", budget, " must be >= 1"));
  }
  absl::StatusOr<std::vector<double>> path =
      PropagationPath(descriptors, options.feature_weight);
  if (!path.ok()) return path.status();
  const PathCosts costs(std::move(*path));
  const int n = costs.size();
  const int k_max = std::min(budget, n);
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // best[j][k]: least error of frames 0..k with j + 1 keyframes, the last
  // at k; from[j][k]: the keyframe before it.
  std::vector<std::vector<double>> best(k_max, std::vector<double>(n, kInf));
  std::vector<std::vector<int>> from(k_max, std::vector<int>(n, -1));
  for (int k = 0; k < n; ++k) best[0][k] = costs.Before(k, 0, k);
  for (int j = 1; j < k_max; ++j) {
    for (int k = j; k < n; ++k) {
      for (int p = j - 1; p < k; ++p) {
        if (best[j - 1][p] == kInf) continue;
        const double c =
            best[j - 1][p] + costs.Between(p, k, options.assignment);
        if (c < best[j][k]) {
          best[j][k] = c;
          from[j][k] = p;
        }
      }
    }
  }
  PropagationKeyframes out;
  int last = 0;
  for (int j = 0; j < k_max; ++j) {
    double total = kInf;
    for (int k = j; k < n; ++k) {
      const double c = best[j][k] + costs.After(k, k + 1, n);
      if (c < total) {
        total = c;
        if (j == k_max - 1) last = k;
      }
    }
    out.predicted_error.push_back(total);
  }
  for (int j = k_max - 1, k = last; j >= 0; k = from[j][k], --j) {
    out.keyframes.push_back(k);
  }
  std::reverse(out.keyframes.begin(), out.keyframes.end());
  return out;
}

absl::StatusOr<std::vector<int>> AllocateBudget(
    const std::vector<std::vector<double>>& error_by_budget, int budget) {
  const int s = static_cast<int>(error_by_budget.size());
  if (s == 0) return absl::InvalidArgumentError("budget: no sequences");
  int most = 0;
  for (const std::vector<double>& errors : error_by_budget) {
    if (errors.empty()) {
      return absl::InvalidArgumentError(
          "budget: a sequence without predicted errors");
    }
    most += static_cast<int>(errors.size());
  }
  if (budget < s || budget > most) {
    return absl::InvalidArgumentError(absl::StrCat(
        "budget ", budget, " must be between the number of sequences (", s,
        ") and the keyframes their errors allow (", most, ")"));
  }
  std::vector<int> count(s, 1);
  for (int spent = s; spent < budget; ++spent) {
    int pick = -1;
    double gain = -std::numeric_limits<double>::infinity();
    for (int i = 0; i < s; ++i) {
      const std::vector<double>& e = error_by_budget[i];
      if (count[i] >= static_cast<int>(e.size())) continue;
      const double g = e[count[i] - 1] - e[count[i]];
      if (g > gain) {
        gain = g;
        pick = i;
      }
    }
    ++count[pick];
  }
  return count;
}

}  // namespace transeg::selection
