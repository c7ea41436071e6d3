// File: core/nn/matrix.h
//
// The dense types every kernel in core/nn works on. Activations are row-major
// [tokens, channels] so that one token is one contiguous row, the layout of
// PyTorch's [B, N, C] tensors with B = 1.
#ifndef TRANSEG_CORE_NN_MATRIX_H_
#define TRANSEG_CORE_NN_MATRIX_H_

#include <Eigen/Core>

namespace transeg::nn {

// Row-major float32 matrix: [rows, cols], row r contiguous.
using RowMatrix =
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A column vector of float32 (biases, LayerNorm affine parameters, tokens).
using Vector = Eigen::VectorXf;

// y = x W^T + b, as torch.nn.Linear.
struct LinearWeights {
  // [out_features, in_features], as stored by PyTorch.
  RowMatrix weight;
  // [out_features].
  Vector bias;
};

// y = (x - mean) / sqrt(var + eps) * gamma + beta over the last axis.
struct LayerNormWeights {
  // [channels] scale.
  Vector gamma;
  // [channels] shift.
  Vector beta;
};

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_MATRIX_H_
