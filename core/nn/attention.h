// File: core/nn/attention.h
//
// Multi-head scaled dot-product self-attention in the layout of timm/DINO's
// Attention module: one fused projection qkv [T, 3C] whose columns are
// [q (all heads) | k | v], head h at columns h*d .. (h+1)*d of each part.
//
// The default path is tiled in the manner of FlashAttention: for each block
// of queries it walks the keys in blocks, keeping a running row maximum m,
// running sum l and unnormalised output O ("online softmax"):
//   S = (Q_i K_j^T) * scale,  m' = max(m, rowmax S),  P = exp(S - m'),
//   l' = l * exp(m - m') + rowsum P,  O' = O * exp(m - m') + P V_j,
// and at the end O / l = softmax(Q K^T * scale) V. Working memory is
// O(T * d + tile^2) per thread; no [T, T] matrix exists. Only when the caller
// asks for the attention probabilities is the full [heads, T, T] tensor built
// (that path keeps its rounding: Eigen products, softmax over whole rows).
#ifndef TRANSEG_CORE_NN_ATTENTION_H_
#define TRANSEG_CORE_NN_ATTENTION_H_

#include "core/nn/matrix.h"

namespace transeg::nn {

struct AttentionOptions {
  // Number of heads; qkv.cols() must be 3 * num_heads * head_dim.
  int num_heads = 1;
  // Channels per head (64 for every DINO ViT).
  int head_dim = 64;
  // Multiplier of Q K^T (DINO: head_dim^-0.5 = 0.125).
  float scale = 0.125f;
  // Queries per tile. A multiple of 48 fills every row panel of the GEMM
  // kernel (8, 16, 24 or 48 rows with SSE, AVX, AVX2 + FMA or AVX-512);
  // other sizes are padded up to whole panels.
  int query_tile = 96;
  // Keys per tile. Per thread the tiled path holds the scores and the packed
  // probabilities of one tile (2 x query_tile x key_tile floats, 192 KB) and
  // one head's packed K and V (2 x T x head_dim floats).
  int key_tile = 256;
  // Threads: the tiled path splits each head's key-tile packing and then its
  // query tiles over them, the probabilities path its (head, query tile)
  // pairs.
  int num_threads = 1;
};

// For the queries [query_begin, query_end) of the T = qkv.rows() tokens,
// computes out [query_end - query_begin, num_heads * head_dim] =
// concat_h softmax(Q_h K_h^T * scale) V_h over all T keys, heads side by side
// as torch's transpose(1,2).reshape(B,N,C). `out` is caller-sized. When
// `probabilities` is non-null it points to a [num_heads, T, T] C-order buffer
// whose rows of these queries receive the softmaxed attention (rows sum to 1)
// and the untiled path runs. Disjoint query ranges may run concurrently on
// one qkv. Preconditions: qkv.cols() == 3 * num_heads * head_dim,
// 0 <= query_begin <= query_end <= T; `out` does not alias `qkv`.
void SelfAttention(const RowMatrix& qkv, const AttentionOptions& options,
                   Eigen::Index query_begin, Eigen::Index query_end,
                   Eigen::Ref<RowMatrix> out, float* probabilities);

}  // namespace transeg::nn

#endif  // TRANSEG_CORE_NN_ATTENTION_H_
