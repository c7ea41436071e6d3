// File: core/selection/fps.cc
//
// Farthest point sampling, eq. 2 and eq. 3 of design.md §1.2.
//
// Hoyer's label_selection.py builds the N x N distance matrix; we keep only
// min_sq[i] = min_{j in R_A} ||Phi_i - Phi_j||^2, O(N) beside the pool.
//
// Updating min_sq for all N rows after every pick streams the whole pool
// (N * d floats) k times: at 100k x 384 x 744 that is 114 GB of memory
// traffic. Instead the update is lazy (as in lazy greedy submodular
// maximisation): min_sq only decreases as R_A grows, so a stale value is an
// upper bound of the true one, and so is the score sqrt(min_sq) + lambda * E.
// A max-heap holds every candidate with its last computed score; the top is
// brought up to date (distances to the picks made since its last update,
// which stay in cache) and re-inserted, until the top is up to date: its
// exact score is then >= every other bound >= every other exact score, and
// the heap order (score, then lower index) makes it eq. 3's argmax with ties
// to the lowest index. The distances are the same float expressions as an
// eager update, so the picks are identical; only fewer of them are computed
// (a new pick rarely becomes a row's nearest). Worst case: O(N * k * d)
// time, as eager. Stale tops are refreshed in batches over the threads.
#include "core/selection/fps.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/nn/parallel.h"

namespace transeg::selection {
namespace {

// Distance terms (rows x pending picks x d) below which a refresh batch runs
// on the calling thread.
constexpr int64_t kMinParallelWork = int64_t{1} << 20;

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

// A heap entry: the candidate's score as of its last update. The max-heap's
// top is the highest score, equal scores the lowest index.
struct Entry {
  double score;
  int64_t index;
};
bool Below(const Entry& a, const Entry& b) {
  return a.score < b.score || (a.score == b.score && a.index > b.index);
}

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
  // updated[i]: how many entries of `picks` min_sq[i] accounts for.
  std::vector<int> updated(n, 0);
  std::vector<uint8_t> in_set(n, 0);
  std::vector<Pick> picks;
  picks.reserve(budget);
  for (int s : seeds) {
    picks.push_back(Pick{s, 0.0, uncertainty_of(s), 0.0});
    in_set[s] = 1;
  }
  auto score_of = [&](int64_t i) {
    return std::sqrt(static_cast<double>(min_sq[i])) +
           options.lambda * uncertainty_of(i);
  };
  // Brings row i up to date with picks[updated[i]..].
  auto refresh = [&](int64_t i) {
    const auto phi_i = descriptors.row(i);
    float m = min_sq[i];
    const int k = static_cast<int>(picks.size());
    for (int a = updated[i]; a < k; ++a) {
      m = std::min(m, (phi_i - descriptors.row(picks[a].index)).squaredNorm());
    }
    min_sq[i] = m;
    updated[i] = k;
  };

  // Every row against the seeds (one streaming pass over the pool), then the
  // heap of all candidates.
  nn::ParallelFor(n, options.num_threads, 1024,
                  [&](int64_t begin, int64_t end) {
                    for (int64_t i = begin; i < end; ++i) {
                      if (!in_set[i]) refresh(i);
                    }
                  });
  std::vector<Entry> heap;
  heap.reserve(n - seeds.size());
  for (int64_t i = 0; i < n; ++i) {
    if (!in_set[i]) heap.push_back(Entry{score_of(i), i});
  }
  std::make_heap(heap.begin(), heap.end(), Below);

  const size_t max_batch =
      16 * static_cast<size_t>(std::max(1, options.num_threads));
  std::vector<int64_t> stale;
  while (static_cast<int>(picks.size()) < budget) {
    // Pop stale tops; an up-to-date top with nothing pending is the argmax.
    const int k = static_cast<int>(picks.size());
    stale.clear();
    while (!heap.empty() && updated[heap.front().index] != k &&
           stale.size() < max_batch) {
      stale.push_back(heap.front().index);
      std::pop_heap(heap.begin(), heap.end(), Below);
      heap.pop_back();
    }
    if (!stale.empty()) {
      // Threads only pay for a batch of at least ~kMinParallelWork distance
      // terms: starting them costs tens of microseconds.
      int64_t work = 0;
      for (int64_t i : stale) work += (k - updated[i]) * descriptors.cols();
      const int threads = work >= kMinParallelWork ? options.num_threads : 1;
      nn::ParallelFor(static_cast<int64_t>(stale.size()), threads, 8,
                      [&](int64_t begin, int64_t end) {
                        for (int64_t b = begin; b < end; ++b) refresh(stale[b]);
                      });
      for (int64_t i : stale) {
        heap.push_back(Entry{score_of(i), i});
        std::push_heap(heap.begin(), heap.end(), Below);
      }
      continue;
    }
    // Non-empty: budget <= N leaves a candidate for every pick.
    const Entry top = heap.front();
    std::pop_heap(heap.begin(), heap.end(), Below);
    heap.pop_back();
    picks.push_back(Pick{static_cast<int>(top.index),
                         std::sqrt(static_cast<double>(min_sq[top.index])),
                         uncertainty_of(top.index), top.score});
    in_set[top.index] = 1;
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
