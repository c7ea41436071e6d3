// File: tests/core/nn/attention_test.cc
#include "core/nn/attention.h"

#include <cmath>
#include <vector>

#include "gtest/gtest.h"

namespace transeg::nn {
namespace {

// softmax(Q K^T * scale) V per head in double, the definition.
RowMatrix Reference(const RowMatrix& qkv, int heads, int d, double scale,
                    std::vector<double>* probs) {
  const int t = static_cast<int>(qkv.rows());
  const int c = heads * d;
  RowMatrix out(t, c);
  probs->assign(static_cast<size_t>(heads) * t * t, 0);
  for (int h = 0; h < heads; ++h) {
    for (int i = 0; i < t; ++i) {
      std::vector<double> s(t);
      double m = -1e300;
      for (int j = 0; j < t; ++j) {
        double dot = 0;
        for (int k = 0; k < d; ++k)
          dot += double{qkv(i, h * d + k)} * qkv(j, c + h * d + k);
        s[j] = dot * scale;
        m = std::max(m, s[j]);
      }
      double sum = 0;
      for (double& v : s) sum += (v = std::exp(v - m));
      for (int j = 0; j < t; ++j)
        (*probs)[(static_cast<size_t>(h) * t + i) * t + j] = s[j] / sum;
      for (int k = 0; k < d; ++k) {
        double acc = 0;
        for (int j = 0; j < t; ++j)
          acc += s[j] / sum * qkv(j, 2 * c + h * d + k);
        out(i, h * d + k) = static_cast<float>(acc);
      }
    }
  }
  return out;
}

struct Case {
  int tokens, heads, d, query_tile, key_tile, threads;
};

class AttentionTest : public ::testing::TestWithParam<Case> {};

TEST_P(AttentionTest, TiledAndFullMatchTheDefinition) {
  const Case c = GetParam();
  // Scores up to ~+-20 so the online max actually changes between tiles.
  const RowMatrix qkv = RowMatrix::Random(c.tokens, 3 * c.heads * c.d) * 2.5f;
  AttentionOptions options;
  options.num_heads = c.heads;
  options.head_dim = c.d;
  options.scale = 1.0f / std::sqrt(static_cast<float>(c.d));
  options.query_tile = c.query_tile;
  options.key_tile = c.key_tile;
  options.num_threads = c.threads;
  std::vector<double> ref_probs;
  const RowMatrix ref = Reference(qkv, c.heads, c.d, options.scale, &ref_probs);

  RowMatrix tiled(c.tokens, c.heads * c.d);
  SelfAttention(qkv, options, 0, c.tokens, tiled, nullptr);
  EXPECT_LT((tiled - ref).cwiseAbs().maxCoeff(), 2e-5);

  // Query ranges computed separately (as the ViT's row workers do) give the
  // same rows.
  RowMatrix split(c.tokens, c.heads * c.d);
  const int mid = c.tokens / 3;
  SelfAttention(qkv, options, 0, mid, split.topRows(mid), nullptr);
  SelfAttention(qkv, options, mid, c.tokens, split.bottomRows(c.tokens - mid),
                nullptr);
  EXPECT_LT((split - ref).cwiseAbs().maxCoeff(), 2e-5);

  RowMatrix full(c.tokens, c.heads * c.d);
  std::vector<float> probs(static_cast<size_t>(c.heads) * c.tokens * c.tokens,
                           -1.0f);
  SelfAttention(qkv, options, 0, c.tokens, full, probs.data());
  EXPECT_LT((full - ref).cwiseAbs().maxCoeff(), 2e-5);
  ASSERT_EQ(probs.size(), ref_probs.size());
  double max_diff = 0;
  for (size_t i = 0; i < probs.size(); ++i) {
    max_diff = std::max(max_diff, std::abs(probs[i] - ref_probs[i]));
  }
  EXPECT_LT(max_diff, 1e-6);
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, AttentionTest,
    ::testing::Values(Case{1, 1, 64, 128, 256, 1},    // CLS only
                      Case{5, 2, 8, 2, 3, 1},         // ragged tiles
                      Case{197, 3, 64, 128, 256, 2},  // vit_tiny/16 at 224
                      Case{300, 2, 64, 64, 32, 2},    // many key tiles
                      Case{65, 1, 16, 128, 256,
                           3}));  // more threads than tiles

}  // namespace
}  // namespace transeg::nn
