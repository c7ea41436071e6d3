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

// The tiled path (packed GEMMs, panel-padded query tiles, the vectorised
// exp) against the full softmax of the attention-probabilities path, for
// token counts that are no multiple of any tile and tiles below, at and
// above the GEMM kernel's row panel (8 to 48 queries). In head 0 key 1
// scores 1000 * scale >= 125 for every query (q[0] = 1, k_1 = (1000, 0,
// ...)) and every other key under ~2, so all other exponentials underflow
// and the output is V_1. In head 1 keys 1 and T - 2 score up to ~+-50, the
// others under ~2: rows with a flat softmax whose sums over a key tile must
// not lose precision with the tile's length. Tolerance 4e-6 on outputs up to
// ~1; 2e-5 for key tiles under 48, where each query row's sum and output are
// rescaled once per key tile (as before the packed path).
TEST(AttentionTilesTest, TiledEqualsFullSoftmaxForEveryTileShape) {
  struct Shape {
    int tokens, heads, d;
  };
  struct Tiles {
    int query_tile, key_tile;
  };
  for (const Shape shape :
       {Shape{7, 2, 8}, Shape{97, 2, 16}, Shape{613, 2, 64}}) {
    RowMatrix qkv = RowMatrix::Random(shape.tokens, 3 * shape.heads * shape.d);
    const int channels = shape.heads * shape.d;
    qkv.col(0).setOnes();
    qkv.block(1, channels, 1, shape.d).setZero();
    qkv(1, channels) = 1000.0f;
    qkv.block(1, channels + shape.d, 1, channels - shape.d) *= 40.0f;
    qkv.block(shape.tokens - 2, channels + shape.d, 1, channels - shape.d) *=
        40.0f;
    AttentionOptions options;
    options.num_heads = shape.heads;
    options.head_dim = shape.d;
    options.scale = 1.0f / std::sqrt(static_cast<float>(shape.d));
    RowMatrix full(shape.tokens, channels);
    std::vector<float> probs(static_cast<size_t>(shape.heads) * shape.tokens *
                             shape.tokens);
    SelfAttention(qkv, options, 0, shape.tokens, full, probs.data());
    for (const Tiles tiles :
         {Tiles{1, 1}, Tiles{5, 3}, Tiles{24, 7}, Tiles{13, 64}, Tiles{48, 100},
          Tiles{100, 48}, Tiles{192, 256}, Tiles{256, 512}}) {
      options.query_tile = tiles.query_tile;
      options.key_tile = tiles.key_tile;
      RowMatrix tiled(shape.tokens, channels);
      SelfAttention(qkv, options, 0, shape.tokens, tiled, nullptr);
      const double tolerance = tiles.key_tile >= 48 ? 4e-6 : 2e-5;
      EXPECT_LT((tiled - full).cwiseAbs().maxCoeff(), tolerance)
          << "tokens " << shape.tokens << " query_tile " << tiles.query_tile
          << " key_tile " << tiles.key_tile;
      const RowMatrix v1 = qkv.block(1, 2 * channels, 1, shape.d);
      EXPECT_LT(
          (tiled.leftCols(shape.d).rowwise() - v1.row(0)).cwiseAbs().maxCoeff(),
          1e-6)
          << "tokens " << shape.tokens << " query_tile " << tiles.query_tile
          << " key_tile " << tiles.key_tile;
    }
  }
}

}  // namespace
}  // namespace transeg::nn
