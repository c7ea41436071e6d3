// File: tests/core/vit/golden.h
//
// Comparison of VitModel outputs with the PyTorch goldens of
// tests/testdata/vit (make_fixtures.py, make_dinov2_fixtures.py): the issue's
// 1e-4 max abs difference, with the measured difference recorded as a test
// property.
#ifndef TRANSEG_TESTS_CORE_VIT_GOLDEN_H_
#define TRANSEG_TESTS_CORE_VIT_GOLDEN_H_

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include "core/io/npy.h"
#include "core/vit/vit_model.h"
#include "gtest/gtest.h"

namespace transeg::vit::testing {

inline constexpr double kTolerance = 1e-4;
inline const std::filesystem::path kFixtures = "tests/testdata/vit";

inline io::Tensor Golden(const std::string& name) {
  auto t = io::ReadNpy(kFixtures / name);
  EXPECT_TRUE(t.ok()) << t.status();
  return t.ok() ? *std::move(t) : io::Tensor{};
}

// Max |a - golden| over all elements; -1 when the sizes differ.
inline double MaxDiff(const float* a, size_t n, const io::Tensor& golden) {
  if (golden.values.size() != n) return -1;
  double m = 0;
  for (size_t i = 0; i < n; ++i) {
    m = std::max(m, std::abs(static_cast<double>(a[i]) - golden.values[i]));
  }
  return m;
}

// Expects `a` within kTolerance of the golden `name`; returns the difference.
inline double ExpectNearGolden(const float* a, size_t n,
                               const std::string& name) {
  const double d = MaxDiff(a, n, Golden(name));
  EXPECT_GE(d, 0) << name << ": size mismatch";
  EXPECT_LE(d, kTolerance) << name;
  return d;
}

// Patch tokens, CLS and (when the model has registers) the register tokens of
// `out` against <prefix>_{patch_tokens,cls_token,register_tokens}.npy; records
// <prefix>_max_abs_diff.
inline void ExpectMatchesGolden(const VitOutput& out,
                                const std::string& prefix) {
  const io::Tensor tokens = Golden(prefix + "_patch_tokens.npy");
  ASSERT_EQ(tokens.shape.size(), 2u);
  EXPECT_EQ(out.patch_tokens.rows(), tokens.shape[0]);
  EXPECT_EQ(out.patch_tokens.cols(), tokens.shape[1]);
  double d = ExpectNearGolden(out.patch_tokens.data(), out.patch_tokens.size(),
                              prefix + "_patch_tokens.npy");
  d = std::max(d, ExpectNearGolden(out.cls_token.data(), out.cls_token.size(),
                                   prefix + "_cls_token.npy"));
  if (out.register_tokens.rows() > 0) {
    d = std::max(d, ExpectNearGolden(out.register_tokens.data(),
                                     out.register_tokens.size(),
                                     prefix + "_register_tokens.npy"));
  }
  ::testing::Test::RecordProperty(prefix + "_max_abs_diff", std::to_string(d));
}

}  // namespace transeg::vit::testing

#endif  // TRANSEG_TESTS_CORE_VIT_GOLDEN_H_
