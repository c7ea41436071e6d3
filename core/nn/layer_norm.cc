// File: core/nn/layer_norm.cc
#include "core/nn/layer_norm.h"

#include <cmath>

namespace transeg::nn {

void LayerNorm(const Eigen::Ref<const RowMatrix>& x, const LayerNormWeights& w,
               float eps, Eigen::Ref<RowMatrix> y) {
  const Eigen::Index channels = x.cols();
  const auto gamma = w.gamma.transpose().array();
  const auto beta = w.beta.transpose().array();
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    // Two passes (mean, then the mean of squared deviations) in float32: the
    // deviations are centred, so no cancellation as in E[x^2] - E[x]^2.
    const auto row = x.row(r).array();
    const float mean = row.sum() / static_cast<float>(channels);
    const float var =
        (row - mean).square().sum() / static_cast<float>(channels);
    const float inv_std = 1.0f / std::sqrt(var + eps);
    y.row(r).array() = (row - mean) * inv_std * gamma + beta;
  }
}

}  // namespace transeg::nn
