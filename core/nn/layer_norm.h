// File: core/nn/layer_norm.h
//
// LayerNorm over the last axis (torch.nn.LayerNorm(C, eps)).
#ifndef TRANSEG_CORE_NN_LAYER_NORM_H_
#define TRANSEG_CORE_NN_LAYER_NORM_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// Each row r of x [rows, C]: y_r = (x_r - mean) / sqrt(var + eps) * gamma +
// beta, with the biased variance (divide by C) as PyTorch. `y` is caller-sized
// like x and may be the same block (in place). Preconditions: gamma and beta
// have C entries.
void LayerNorm(const Eigen::Ref<const RowMatrix>& x, const LayerNormWeights& w,
               float eps, Eigen::Ref<RowMatrix> y);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_LAYER_NORM_H_
