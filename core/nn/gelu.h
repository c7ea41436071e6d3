// File: core/nn/gelu.h
//
// GELU with the exact error function, torch.nn.GELU(approximate='none'):
// gelu(x) = 0.5 x (1 + erf(x / sqrt(2))). DINO uses this form; the tanh
// approximation differs by up to 4e-4 (../shared/docs/research/dino.md §1).
#ifndef TRANSEG_CORE_NN_GELU_H_
#define TRANSEG_CORE_NN_GELU_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

// Applies exact-erf GELU to every element of x in place.
void GeluInPlace(Eigen::Ref<RowMatrix> x);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_GELU_H_
