// File: core/nn/gelu.cc
#include "core/nn/gelu.h"

#include <unsupported/Eigen/SpecialFunctions>

#include "core/nn/parallel.h"

namespace transeg::nn {

void GeluInPlace(int num_threads, RowMatrix* x) {
  constexpr float kInvSqrt2 = 0.70710678118654752440f;
  // Eigen's float erf is a vectorised rational approximation accurate to a
  // few ulp, far inside the 1e-4 budget against torch (tests/core/nn).
  ParallelFor(x->rows(), num_threads, 16, [&](int64_t begin, int64_t end) {
    auto block = x->middleRows(begin, end - begin).array();
    block = 0.5f * block * (1.0f + (block * kInvSqrt2).erf());
  });
}

}  // namespace transeg::nn
