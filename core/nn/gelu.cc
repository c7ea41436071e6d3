// File: core/nn/gelu.cc
#include "core/nn/gelu.h"

#include <unsupported/Eigen/SpecialFunctions>

namespace transeg::nn {

void GeluInPlace(Eigen::Ref<RowMatrix> x) {
  constexpr float kInvSqrt2 = 0.70710678118654752440f;
  // Eigen's float erf is a vectorised rational approximation accurate to a
  // few ulp, far inside the 1e-4 budget against torch (tests/core/nn).
  auto a = x.array();
  a = 0.5f * a * (1.0f + (a * kInvSqrt2).erf());
}

}  // namespace transeg::nn
