// File: tests/core/selection/random_pool.h
//
// Seeded i.i.d. N(0, 1) descriptor pools for the selection tests.
#ifndef TRANSEG_TESTS_CORE_SELECTION_RANDOM_POOL_H_
#define TRANSEG_TESTS_CORE_SELECTION_RANDOM_POOL_H_

#include <random>

#include "core/nn/matrix.h"

namespace transeg::selection {

// [n, d] standard normal values from std::mt19937(seed).
inline nn::RowMatrix RandomPool(int n, int d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  nn::RowMatrix x(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) x(i, j) = gauss(rng);
  }
  return x;
}

}  // namespace transeg::selection

#endif  // TRANSEG_TESTS_CORE_SELECTION_RANDOM_POOL_H_
