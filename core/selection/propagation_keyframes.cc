// File: core/selection/propagation_keyframes.cc
#include "core/selection/propagation_keyframes.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>

#include "absl/strings/str_cat.h"
#include "core/selection/frame_indices.h"
#include "core/util/status_macros.h"

namespace transeg::selection {
namespace {

// Weighted sums of |P(t) - P(k)| (and of the bidirectional variance) over
// frame ranges in O(1), from prefix sums of w(t), w(t) P(t) and w(t) P(t)^2.
class PathCosts {
 public:
  // `weights`: empty (every frame 1) or one per frame of `path`.
  PathCosts(std::vector<double> path, const std::vector<double>& weights)
      : path_(std::move(path)) {
    const size_t n = path_.size();
    weight_.assign(n + 1, 0.0);
    prefix_.assign(n + 1, 0.0);
    squares_.assign(n + 1, 0.0);
    for (size_t t = 0; t < n; ++t) {
      const double w = weights.empty() ? 1.0 : weights[t];
      weight_[t + 1] = weight_[t] + w;
      prefix_[t + 1] = prefix_[t] + w * path_[t];
      squares_[t + 1] = squares_[t] + w * path_[t] * path_[t];
    }
  }
  int size() const { return static_cast<int>(path_.size()); }

  // Frames [a, b) labelled from a keyframe k <= a: sum w(t) (P(t) - P(k)).
  double After(int k, int a, int b) const {
    if (a >= b) return 0.0;
    return (prefix_[b] - prefix_[a]) - (weight_[b] - weight_[a]) * path_[k];
  }
  // Frames [a, b) labelled from a keyframe k >= b: sum w(t) (P(k) - P(t)).
  double Before(int k, int a, int b) const {
    if (a >= b) return 0.0;
    return (weight_[b] - weight_[a]) * path_[k] - (prefix_[b] - prefix_[a]);
  }
  // Frames strictly between keyframes k1 < k2.
  double Between(int k1, int k2, BatchAssignment assignment) const {
    if (assignment == BatchAssignment::kForward) {
      return After(k1, k1 + 1, k2);
    }
    // Sum of w (x - a)(b - x) / (b - a) over the frames' x = P(t), from the
    // weighted sums of 1, x and x^2.
    const double a = path_[k1];
    const double b = path_[k2];
    if (b <= a) return 0.0;
    const double s0 = weight_[k2] - weight_[k1 + 1];
    const double s1 = prefix_[k2] - prefix_[k1 + 1];
    const double s2 = squares_[k2] - squares_[k1 + 1];
    return (-s2 + (a + b) * s1 - s0 * a * b) / (b - a);
  }

 private:
  std::vector<double> path_;
  std::vector<double> weight_;
  std::vector<double> prefix_;
  std::vector<double> squares_;
};

// The predicted error of each frame (unweighted, path units) with
// `keyframes` (ascending, distinct, in range): 0 at a keyframe.
std::vector<double> FrameErrors(const std::vector<double>& path,
                                const std::vector<int>& keyframes,
                                BatchAssignment assignment) {
  const int n = static_cast<int>(path.size());
  std::vector<double> error(n, 0.0);
  for (int t = 0; t < keyframes.front(); ++t) {
    error[t] = path[keyframes.front()] - path[t];
  }
  for (size_t i = 0; i < keyframes.size(); ++i) {
    const int a = keyframes[i];
    const int b = i + 1 < keyframes.size() ? keyframes[i + 1] : n;
    for (int t = a + 1; t < b; ++t) {
      const double d1 = path[t] - path[a];
      if (b == n || assignment == BatchAssignment::kForward) {
        error[t] = d1;
        continue;
      }
      const double d2 = path[b] - path[t];
      error[t] = d1 + d2 > 0.0 ? d1 * d2 / (d1 + d2) : 0.0;
    }
  }
  return error;
}

}  // namespace

std::vector<double> DescriptorSteps(const nn::RowMatrix& descriptors) {
  std::vector<double> step(descriptors.rows(), 0.0);
  for (Eigen::Index t = 1; t < descriptors.rows(); ++t) {
    step[t] = (descriptors.row(t) - descriptors.row(t - 1)).norm();
  }
  return step;
}

absl::StatusOr<std::vector<double>> PropagationPath(
    const std::vector<double>& steps, double feature_weight) {
  const size_t n = steps.size();
  if (n < 1) return absl::InvalidArgumentError("keyframes: no frames");
  if (!(feature_weight >= 0.0 && feature_weight <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "keyframes: feature weight ", feature_weight, " must be in [0, 1]"));
  }
  double total = 0.0;
  for (size_t t = 1; t < n; ++t) {
    if (!(steps[t] >= 0.0 && std::isfinite(steps[t]))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "keyframes: step ", t, " is ", steps[t], ", not finite and >= 0"));
    }
    total += steps[t];
  }
  const double mean = n > 1 ? total / (n - 1) : 0.0;
  std::vector<double> path(n, 0.0);
  for (size_t t = 1; t < n; ++t) {
    const double change = mean > 0.0 ? steps[t] / mean : 1.0;
    path[t] = path[t - 1] + (1.0 - feature_weight) + feature_weight * change;
  }
  return path;
}

absl::StatusOr<std::vector<double>> PropagationPath(
    const nn::RowMatrix& descriptors, double feature_weight) {
  return PropagationPath(DescriptorSteps(descriptors), feature_weight);
}

absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const nn::RowMatrix& descriptors, int budget,
    const PropagationKeyframeOptions& options) {
  return SelectPropagationKeyframes(DescriptorSteps(descriptors), budget,
                                    options);
}

absl::StatusOr<PropagationKeyframes> SelectPropagationKeyframes(
    const std::vector<double>& steps, int budget,
    const PropagationKeyframeOptions& options) {
  const int frames = static_cast<int>(steps.size());
  if (options.first_new >= 0) {
    // first_new as a fixed keyframe, and budget - 1 around it; then counted
    // as new: j new keyframes are first_new and j - 1 chosen.
    if (budget < 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "keyframes: budget ", budget, " must be >= 1 with a first pick"));
    }
    if (options.first_new >= frames) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframes: first pick ", options.first_new,
                       " is outside 0..", frames - 1));
    }
    if (std::count(options.fixed_keyframes.begin(),
                   options.fixed_keyframes.end(), options.first_new) > 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframes: first pick ", options.first_new,
                       " is a fixed keyframe already"));
    }
    PropagationKeyframeOptions around = options;
    around.first_new = -1;
    around.fixed_keyframes.push_back(options.first_new);
    absl::StatusOr<PropagationKeyframes> out =
        SelectPropagationKeyframes(steps, budget - 1, around);
    if (!out.ok()) return out.status();
    out->added.insert(std::upper_bound(out->added.begin(), out->added.end(),
                                       options.first_new),
                      options.first_new);
    out->predicted_error.insert(out->predicted_error.begin(), out->fixed_error);
    out->fixed_error = std::numeric_limits<double>::infinity();
    if (!options.fixed_keyframes.empty()) {
      PropagationKeyframeOptions fixed_only = options;
      fixed_only.first_new = -1;
      absl::StatusOr<PropagationKeyframes> base =
          SelectPropagationKeyframes(steps, 0, fixed_only);
      if (!base.ok()) return base.status();
      out->fixed_error = base->fixed_error;
    }
    return out;
  }
  std::vector<int> fixed = options.fixed_keyframes;
  if (budget < 0 || (budget == 0 && fixed.empty())) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes: budget ", budget, " must be >= 1",
                     fixed.empty() ? "" : " (>= 0 with fixed keyframes)"));
  }
  absl::StatusOr<std::vector<double>> path =
      PropagationPath(steps, options.feature_weight);
  if (!path.ok()) return path.status();
  const std::vector<double>& weights = options.frame_weights;
  if (!weights.empty() && static_cast<int>(weights.size()) != frames) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes: ", weights.size(), " frame weights for ",
                     frames, " frames"));
  }
  for (size_t t = 0; t < weights.size(); ++t) {
    if (!(weights[t] >= 0.0 && std::isfinite(weights[t]))) {
      return absl::InvalidArgumentError(absl::StrCat("keyframes: frame weight ",
                                                     t, " is ", weights[t],
                                                     ", not finite and >= 0"));
    }
  }
  const PathCosts costs(std::move(*path), weights);
  const int n = costs.size();
  TRANSEG_RETURN_IF_ERROR(
      SortDistinctFrames(fixed, n, "keyframes: fixed keyframe"));
  std::vector<char> is_fixed(n, 0);
  for (int f : fixed) is_fixed[f] = 1;
  // fixed_before[k]: the last fixed keyframe before k, -1 when none. A step
  // from keyframe p to keyframe k may not pass a fixed one, so p >= it.
  std::vector<int> fixed_before(n, -1);
  for (int k = 1; k < n; ++k) {
    fixed_before[k] = is_fixed[k - 1] ? k - 1 : fixed_before[k - 1];
  }
  const int last_fixed = fixed.empty() ? -1 : fixed.back();
  const int k_max = std::min(budget, n - static_cast<int>(fixed.size()));
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // best[j][k]: least error of frames 0..k with keyframes up to k, the last
  // at k, j of them new (every fixed one up to k among them); from[j][k]:
  // the keyframe before k.
  std::vector<std::vector<double>> best(k_max + 1,
                                        std::vector<double>(n, kInf));
  std::vector<std::vector<int>> from(k_max + 1, std::vector<int>(n, -1));
  for (int j = 0; j <= k_max; ++j) {
    for (int k = 0; k < n; ++k) {
      const int cost = is_fixed[k] ? 0 : 1;  // Of the budget.
      if (j < cost) continue;
      double least = kInf;
      int previous = -1;
      // k as the first keyframe: the frames before it come backward.
      if (fixed_before[k] < 0 && j == cost) least = costs.Before(k, 0, k);
      for (int p = std::max(fixed_before[k], 0); p < k; ++p) {
        const double before = best[j - cost][p];
        if (before == kInf) continue;
        const double c = before + costs.Between(p, k, options.assignment);
        if (c < least) {
          least = c;
          previous = p;
        }
      }
      best[j][k] = least;
      from[j][k] = previous;
    }
  }
  PropagationKeyframes out;
  out.fixed_error = kInf;
  int last = -1;
  for (int j = fixed.empty() ? 1 : 0; j <= k_max; ++j) {
    double total = kInf;
    // The last keyframe: no fixed one after it.
    for (int k = std::max(last_fixed, 0); k < n; ++k) {
      const double c = best[j][k] + costs.After(k, k + 1, n);
      if (c < total) {
        total = c;
        if (j == k_max) last = k;
      }
    }
    if (j == 0) {
      out.fixed_error = total;
    } else {
      out.predicted_error.push_back(total);
    }
  }
  for (int j = k_max, k = last; k >= 0;) {
    out.keyframes.push_back(k);
    const int previous = from[j][k];
    if (!is_fixed[k]) --j;
    k = previous;
  }
  std::reverse(out.keyframes.begin(), out.keyframes.end());
  for (int k : out.keyframes) {
    if (!is_fixed[k]) out.added.push_back(k);
  }
  return out;
}

absl::StatusOr<std::vector<double>> DisagreementWeights(
    const std::vector<double>& steps, const std::vector<int>& keyframes,
    const std::vector<std::optional<double>>& disagreement,
    const PropagationKeyframeOptions& options) {
  const int n = static_cast<int>(steps.size());
  if (static_cast<int>(disagreement.size()) != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("keyframes: ", disagreement.size(), " disagreements for ",
                     n, " frames"));
  }
  if (keyframes.empty()) {
    return absl::InvalidArgumentError(
        "keyframes: disagreement weights need the keyframes it was measured "
        "with");
  }
  std::vector<int> keys = keyframes;
  TRANSEG_RETURN_IF_ERROR(SortDistinctFrames(keys, n, "keyframes: keyframe"));
  absl::StatusOr<std::vector<double>> path =
      PropagationPath(steps, options.feature_weight);
  if (!path.ok()) return path.status();
  const std::vector<double> predicted =
      FrameErrors(*path, keys, options.assignment);
  double measured = 0.0, modelled = 0.0;
  for (int t = 0; t < n; ++t) {
    if (!disagreement[t].has_value()) continue;
    const double d = *disagreement[t];
    if (!(d >= 0.0 && d <= 1.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("keyframes: disagreement of frame ", t, " is ", d,
                       ", not in [0, 1]"));
    }
    if (predicted[t] <= 0.0) continue;
    measured += d;
    modelled += predicted[t];
  }
  // No measured error (no frame between two keyframes, or the passes agree
  // everywhere): nothing to correct the model by.
  const double pooled = measured > 0.0 ? measured / modelled : 0.0;
  std::vector<double> weights(n, 1.0);
  if (pooled == 0.0) return weights;
  for (int t = 0; t < n; ++t) {
    weights[t] = disagreement[t].has_value() && predicted[t] > 0.0
                     ? *disagreement[t] / predicted[t] / pooled
                     : 1.0;
  }
  return weights;
}

std::vector<int> UniformKeyframes(int n, int k) {
  k = std::clamp(k, 0, std::max(n, 0));
  std::vector<int> keys;
  for (int i = 0; i < k; ++i) {
    keys.push_back(static_cast<int>(static_cast<int64_t>(i) * n / k));
  }
  return keys;
}

absl::StatusOr<std::vector<int>> AllocateBudget(
    const std::vector<std::vector<double>>& error_by_budget, int budget) {
  return AllocateBudget(
      std::vector<double>(error_by_budget.size(),
                          std::numeric_limits<double>::infinity()),
      error_by_budget, budget);
}

absl::StatusOr<std::vector<int>> AllocateBudget(
    const std::vector<double>& base_error,
    const std::vector<std::vector<double>>& error_by_budget, int budget) {
  const int s = static_cast<int>(error_by_budget.size());
  if (s == 0) return absl::InvalidArgumentError("budget: no sequences");
  if (base_error.size() != error_by_budget.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "budget: ", base_error.size(), " base errors for ", s, " sequences"));
  }
  int needed = 0;
  int most = 0;
  std::vector<int> count(s, 0);
  for (int i = 0; i < s; ++i) {
    if (std::isinf(base_error[i])) {
      if (error_by_budget[i].empty()) {
        return absl::InvalidArgumentError(
            "budget: a sequence without keyframes or predicted errors");
      }
      count[i] = 1;
      ++needed;
    }
    most += static_cast<int>(error_by_budget[i].size());
  }
  if (budget < needed || budget > most) {
    return absl::InvalidArgumentError(absl::StrCat(
        "budget ", budget,
        " must be between the number of sequences without keyframes (", needed,
        ") and the keyframes their errors allow (", most, ")"));
  }
  for (int spent = needed; spent < budget; ++spent) {
    int pick = -1;
    double gain = -std::numeric_limits<double>::infinity();
    for (int i = 0; i < s; ++i) {
      const std::vector<double>& e = error_by_budget[i];
      if (count[i] >= static_cast<int>(e.size())) continue;
      const double before = count[i] == 0 ? base_error[i] : e[count[i] - 1];
      const double g = before - e[count[i]];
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
