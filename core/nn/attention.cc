// File: core/nn/attention.cc
#include "core/nn/attention.h"

#include <algorithm>
#include <limits>

#include "core/nn/parallel.h"

namespace transeg::nn {

namespace {

using ConstStridedBlock =
    Eigen::Map<const RowMatrix, Eigen::Unaligned, Eigen::OuterStride<>>;
using ArrayRows = Eigen::Array<float, Eigen::Dynamic, 1>;

// The [rows, d] slice of head `head` in part `part` (0 = q, 1 = k, 2 = v)
// starting at token `row`, viewed in place inside qkv.
ConstStridedBlock HeadSlice(const RowMatrix& qkv, int part, int head, int d,
                            Eigen::Index row, Eigen::Index rows) {
  const Eigen::Index channels = qkv.cols() / 3;
  const float* start = qkv.data() + row * qkv.cols() + part * channels +
                       static_cast<Eigen::Index>(head) * d;
  return ConstStridedBlock(start, rows, d, Eigen::OuterStride<>(qkv.cols()));
}

// One (head, query tile) of the tiled path: the online softmax of the file
// comment over key tiles of `options.key_tile`.
// Writes rows q0 .. q0 + q_rows of head `head` into `out_head` [q_rows, d].
void TiledTile(const RowMatrix& qkv, const AttentionOptions& options, int head,
               Eigen::Index q0, Eigen::Index q_rows,
               Eigen::Ref<RowMatrix> out_head) {
  const int d = options.head_dim;
  const Eigen::Index tokens = qkv.rows();
  // The scale is folded into Q: (Q s) K^T equals (Q K^T) s up to rounding, and
  // exactly so for DINO's power-of-two scale 0.125.
  const RowMatrix q = HeadSlice(qkv, 0, head, d, q0, q_rows) * options.scale;
  RowMatrix acc = RowMatrix::Zero(q_rows, d);
  ArrayRows row_max =
      ArrayRows::Constant(q_rows, -std::numeric_limits<float>::infinity());
  ArrayRows row_sum = ArrayRows::Zero(q_rows);
  RowMatrix scores;
  for (Eigen::Index k0 = 0; k0 < tokens; k0 += options.key_tile) {
    const Eigen::Index k_rows =
        std::min<Eigen::Index>(options.key_tile, tokens - k0);
    scores.resize(q_rows, k_rows);
    scores.noalias() = q * HeadSlice(qkv, 1, head, d, k0, k_rows).transpose();
    const ArrayRows tile_max = scores.rowwise().maxCoeff().array();
    const ArrayRows new_max = row_max.max(tile_max);
    const ArrayRows correction = (row_max - new_max).exp();
    scores.array().colwise() -= new_max;
    scores.array() = scores.array().exp();
    row_sum = row_sum * correction + scores.rowwise().sum().array();
    acc.array().colwise() *= correction;
    acc.noalias() += scores * HeadSlice(qkv, 2, head, d, k0, k_rows);
    row_max = new_max;
  }
  out_head = acc.array().colwise() / row_sum;
}

// One (head, query tile) with the full score rows kept: softmax over all
// keys, written to probabilities[head, q0 : q0 + q_rows, :]. The rows are
// computed in an Eigen-aligned matrix and copied out: Eigen peels reductions
// to the address alignment, so working in the caller's buffer would make the
// rounding depend on where malloc put it.
void FullTile(const RowMatrix& qkv, const AttentionOptions& options, int head,
              Eigen::Index q0, Eigen::Index q_rows,
              Eigen::Ref<RowMatrix> out_head, float* probabilities) {
  const int d = options.head_dim;
  const Eigen::Index tokens = qkv.rows();
  const RowMatrix q = HeadSlice(qkv, 0, head, d, q0, q_rows) * options.scale;
  RowMatrix probs = q * HeadSlice(qkv, 1, head, d, 0, tokens).transpose();
  const ArrayRows row_max = probs.rowwise().maxCoeff().array();
  probs.array().colwise() -= row_max;
  probs.array() = probs.array().exp();
  const ArrayRows row_sum = probs.rowwise().sum().array();
  probs.array().colwise() /= row_sum;
  out_head.noalias() = probs * HeadSlice(qkv, 2, head, d, 0, tokens);
  Eigen::Map<RowMatrix>(
      probabilities + (static_cast<Eigen::Index>(head) * tokens + q0) * tokens,
      q_rows, tokens) = probs;
}

}  // namespace

void SelfAttention(const RowMatrix& qkv, const AttentionOptions& options,
                   Eigen::Index query_begin, Eigen::Index query_end,
                   Eigen::Ref<RowMatrix> out, float* probabilities) {
  const Eigen::Index queries = query_end - query_begin;
  const int d = options.head_dim;
  const int64_t q_tiles =
      (queries + options.query_tile - 1) / options.query_tile;
  // Work items are (head, query tile) pairs; each writes a disjoint block of
  // `out` (and of `probabilities`), so threads share nothing mutable.
  ParallelFor(
      options.num_heads * q_tiles, options.num_threads, 1,
      [&](int64_t begin, int64_t end) {
        for (int64_t item = begin; item < end; ++item) {
          const int head = static_cast<int>(item / q_tiles);
          const Eigen::Index local = (item % q_tiles) * options.query_tile;
          const Eigen::Index q_rows =
              std::min<Eigen::Index>(options.query_tile, queries - local);
          auto out_head =
              out.block(local, static_cast<Eigen::Index>(head) * d, q_rows, d);
          if (probabilities != nullptr) {
            FullTile(qkv, options, head, query_begin + local, q_rows, out_head,
                     probabilities);
          } else {
            TiledTile(qkv, options, head, query_begin + local, q_rows,
                      out_head);
          }
        }
      });
}

}  // namespace transeg::nn
