// File: core/nn/exp_non_positive.h
//
// exp(x) for x <= 0 in plain C++ that the compiler vectorises in a loop (the
// softmax of core/nn/attention.cc), with no intrinsics, so it builds and is
// exact to the bound below on every target.
#ifndef TRANSEG_CORE_NN_EXP_NON_POSITIVE_H_
#define TRANSEG_CORE_NN_EXP_NON_POSITIVE_H_

#include <algorithm>
#include <bit>
#include <cstdint>

namespace transeg::nn {

// exp(x) for x <= 0, as 2^t with t = x log2(e) clamped to >= -125, split
// into an integer n (applied through the exponent bits) and f in [-1/2, 1/2]
// (a degree-6 minimax polynomial, relative error 2e-9). For x in
// [-86.6, 0] the result is within (|t| + 2) * 2^-24 relative of exp(x)
// (1.5e-7 for x in [-1, 0]; exp_non_positive_test); below -86.6 it is
// 2^-125 = 2.4e-38, not the exact value or 0, and -inf gives 2^-125 too.
// x > 0 is outside the contract; NaN gives garbage, never a trap.
// The clamp is an unsigned min on the bit pattern (for negative floats a
// larger pattern is a more negative value; non-negative ones pass), because
// a float compare does not vectorise under -ftrapping-math.
inline float ExpNonPositive(float x) {
  constexpr float kLog2e = 1.44269504088896341f;
  // Adding 1.5 * 2^23 rounds to an integer, held in the low mantissa bits.
  constexpr float kRound = 12582912.0f;
  const uint32_t lowest = std::bit_cast<uint32_t>(-125.0f);
  const float t = std::bit_cast<float>(
      std::min(std::bit_cast<uint32_t>(x * kLog2e), lowest));
  const float rounded = t + kRound;
  const float f = t - (rounded - kRound);
  float p = 1.5353362e-4f;
  p = p * f + 1.3398875e-3f;
  p = p * f + 9.6184369e-3f;
  p = p * f + 5.5503324e-2f;
  p = p * f + 2.4022648e-1f;
  p = p * f + 6.9314718e-1f;
  p = p * f + 1.0f;
  const uint32_t two_to_n = (std::bit_cast<uint32_t>(rounded) + 127u) << 23;
  return p * std::bit_cast<float>(two_to_n);
}

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_EXP_NON_POSITIVE_H_
