// File: tests/core/propagation/dense_reference.h
//
// DINO's label_propagation (eval_video_segmentation.py, dino.md §3) written
// as DINO writes it, for tests and the benchmark: the full N x N affinity per
// context frame, exp(cos / T) multiplied by the 0/1 window mask, top-k over
// all M * N rows of each target column, entries below the k-th zeroed,
// columns normalised, soft labels = S^T aff. Targets are processed in
// column blocks only to bound memory; every target still sees all M * N
// sources. Inputs are L2-normalised features, as the windowed code takes.
#ifndef TRANSEG_TESTS_CORE_PROPAGATION_DENSE_REFERENCE_H_
#define TRANSEG_TESTS_CORE_PROPAGATION_DENSE_REFERENCE_H_

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <utility>
#include <vector>

#include "core/nn/matrix.h"
#include "core/propagation/propagation_kernel.h"

namespace transeg::propagation::testing {

inline nn::RowMatrix DenseLabelPropagation(
    const nn::RowMatrix& target, int grid_h, int grid_w,
    const std::vector<const ContextFrame*>& context, int topk, int neighborhood,
    float temperature, int block = 512) {
  const int n = grid_h * grid_w;
  const int m_count = static_cast<int>(context.size());
  const int c_count = static_cast<int>(context[0]->soft.cols());
  nn::RowMatrix out = nn::RowMatrix::Zero(n, c_count);
  // aff: [M * N sources, block targets], column-major so a column is one
  // target's sources (DINO's layout after transpose(2,1).reshape).
  Eigen::MatrixXf aff;
  std::vector<float> column;
  for (int b0 = 0; b0 < n; b0 += block) {
    const int nb = std::min(block, n - b0);
    aff.resize(static_cast<Eigen::Index>(m_count) * n, nb);
    for (int m = 0; m < m_count; ++m) {
      aff.middleRows(static_cast<Eigen::Index>(m) * n, n).noalias() =
          context[m]->features * target.middleRows(b0, nb).transpose();
    }
    for (int j = 0; j < nb; ++j) {
      const int ti = b0 + j;
      const int ty = ti / grid_w;
      const int tx = ti % grid_w;
      for (int m = 0; m < m_count; ++m) {
        for (int s = 0; s < n; ++s) {
          float& a = aff(static_cast<Eigen::Index>(m) * n + s, j);
          a = std::exp(a / temperature);
          if (neighborhood > 0 && (std::abs(s / grid_w - ty) > neighborhood ||
                                   std::abs(s % grid_w - tx) > neighborhood)) {
            a = 0.0f;
          }
        }
      }
      column.assign(aff.col(j).data(), aff.col(j).data() + aff.rows());
      std::nth_element(column.begin(), column.begin() + (topk - 1),
                       column.end(), std::greater<float>());
      const float kth = column[topk - 1];
      float total = 0.0f;
      for (Eigen::Index r = 0; r < aff.rows(); ++r) {
        float& a = aff(r, j);
        if (a < kth) a = 0.0f;
        total += a;
      }
      for (Eigen::Index r = 0; r < aff.rows(); ++r) {
        const float a = aff(r, j) / total;
        if (a == 0.0f) continue;
        const int m = static_cast<int>(r / n);
        const int s = static_cast<int>(r % n);
        out.row(ti) += a * context[m]->soft.row(s);
      }
    }
  }
  return out;
}

// DINO's frame loop over DenseLabelPropagation: the fixed reference frames
// (the first frame, or a reference set) plus a FIFO of the last
// n_last_frames propagated frames with their soft labels.
class DenseDinoLoop {
 public:
  // `references` must outlive the loop.
  DenseDinoLoop(std::vector<const ContextFrame*> references, int grid_h,
                int grid_w, const PropagationOptions& options)
      : references_(std::move(references)),
        grid_h_(grid_h),
        grid_w_(grid_w),
        options_(options) {}

  // Propagates to the next frame (L2-normalised features) and queues it.
  const ContextFrame& Step(const nn::RowMatrix& features) {
    std::vector<const ContextFrame*> context = references_;
    for (const ContextFrame& f : queue_) context.push_back(&f);
    ContextFrame current;
    current.features = features;
    current.soft = DenseLabelPropagation(
        current.features, grid_h_, grid_w_, context, options_.topk,
        options_.neighborhood, options_.temperature);
    if (static_cast<int>(queue_.size()) == options_.n_last_frames) {
      queue_.pop_front();
    }
    queue_.push_back(std::move(current));
    return queue_.back();
  }

  // Replaces the newest queued frame's soft labels (LabelPropagator::
  // SetNewestContextLabels). Precondition: a frame was stepped.
  void RelabelNewest(nn::RowMatrix soft) {
    queue_.back().soft = std::move(soft);
  }

 private:
  const std::vector<const ContextFrame*> references_;
  const int grid_h_;
  const int grid_w_;
  const PropagationOptions options_;
  std::deque<ContextFrame> queue_;
};

}  // namespace transeg::propagation::testing

#endif  // TRANSEG_TESTS_CORE_PROPAGATION_DENSE_REFERENCE_H_
