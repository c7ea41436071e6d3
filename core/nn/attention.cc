// File: core/nn/attention.cc
#include "core/nn/attention.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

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

// The tiled path's GEMMs run on Eigen's own packing routines and
// block-panel kernel (the ones `noalias() = a * b` uses), called directly so
// that each head's K and V are packed once per call instead of once per
// query tile, and so that the scaled Q is packed without a copy. In Eigen's
// column-major terms the two products are
//   S^T [keys, queries] = K_j [keys, d] * Q_i^T [d, queries],
//   O^T [d, queries] += V_j^T [d, keys] * P^T [keys, queries],
// i.e. row-major S = Q_i K_j^T and O += P V_j. The kernel accumulates
// (C += A B), so S is zeroed before each product.
namespace gemm = Eigen::internal;
using GemmTraits = gemm::gebp_traits<float, float>;
using RowMajorMapper =
    gemm::const_blas_data_mapper<float, Eigen::Index, Eigen::RowMajor>;
using ColMajorMapper =
    gemm::const_blas_data_mapper<float, Eigen::Index, Eigen::ColMajor>;
using ResultMapper =
    gemm::blas_data_mapper<float, Eigen::Index, Eigen::ColMajor>;
using PackKeys =
    gemm::gemm_pack_lhs<float, Eigen::Index, RowMajorMapper, GemmTraits::mr,
                        GemmTraits::LhsProgress, GemmTraits::LhsPacket4Packing,
                        Eigen::RowMajor>;
using PackValues =
    gemm::gemm_pack_lhs<float, Eigen::Index, ColMajorMapper, GemmTraits::mr,
                        GemmTraits::LhsProgress, GemmTraits::LhsPacket4Packing,
                        Eigen::ColMajor>;
using PackRhs = gemm::gemm_pack_rhs<float, Eigen::Index, ColMajorMapper,
                                    GemmTraits::nr, Eigen::ColMajor>;
using Kernel = gemm::gebp_kernel<float, float, Eigen::Index, ResultMapper,
                                 GemmTraits::mr, GemmTraits::nr>;
// Packed blocks start on a 64-byte boundary (the kernel loads them aligned).
constexpr Eigen::Index kPackAlign = 16;

Eigen::Index AlignedFloats(Eigen::Index n) {
  return (n + kPackAlign - 1) / kPackAlign * kPackAlign;
}

// K_j and V_j^T of one head for every key tile, in the kernel's packed lhs
// layout; tile j starts at j * stride() floats of keys() and values().
class PackedKeyTiles {
 public:
  PackedKeyTiles(Eigen::Index tokens, const AttentionOptions& options)
      : tokens_(tokens),
        key_tile_(options.key_tile),
        d_(options.head_dim),
        stride_(AlignedFloats(Eigen::Index{options.key_tile} * d_)),
        num_tiles_((tokens + key_tile_ - 1) / key_tile_),
        keys_(num_tiles_ * stride_),
        values_(num_tiles_ * stride_) {}

  int64_t num_tiles() const { return num_tiles_; }
  Eigen::Index stride() const { return stride_; }
  const float* keys() const { return keys_.data(); }
  const float* values() const { return values_.data(); }

  // Packs key tiles [begin, end) of head `head`; disjoint ranges may run
  // concurrently.
  void Pack(const RowMatrix& qkv, int head, int64_t begin, int64_t end) {
    for (int64_t tile = begin; tile < end; ++tile) {
      const Eigen::Index k0 = tile * key_tile_;
      const Eigen::Index rows = std::min(key_tile_, tokens_ - k0);
      PackKeys()(keys_.data() + tile * stride_,
                 RowMajorMapper(HeadSlice(qkv, 1, head, d_, k0, rows).data(),
                                qkv.cols()),
                 d_, rows);
      PackValues()(values_.data() + tile * stride_,
                   ColMajorMapper(HeadSlice(qkv, 2, head, d_, k0, rows).data(),
                                  qkv.cols()),
                   rows, d_);
    }
  }

 private:
  Eigen::Index tokens_, key_tile_, d_, stride_;
  int64_t num_tiles_;
  Eigen::VectorXf keys_, values_;
};

// Overwrites values[0 .. n) with exp(values[i] - shift) and returns their
// sum; every value must be <= shift (shift is their maximum). Computed as
// 2^t, t = (x - shift) log2(e) clamped to >= -125, split into an integer n
// (applied through the exponent bits) and f in [-1/2, 1/2] (a degree-6
// minimax polynomial, relative error 2e-9). The result is within
// (|t| + 2) * 2^-24 relative of exp(x - shift); below exp(-86.6) it is
// 2^-125 instead of the exact value (absolute error < 3e-38 against a row
// sum >= 1). Plain C++ that the compiler vectorises (the clamp is an integer
// min on the bit pattern, which also orders negative floats, because a
// float compare does not vectorise under -ftrapping-math); the sum is kept
// in kLanes partial sums for the same reason.
float ExpShiftedInPlace(float* values, Eigen::Index n, float shift) {
  constexpr int kLanes = 16;
  constexpr float kLog2e = 1.44269504088896341f;
  // Adding 1.5 * 2^23 rounds to an integer, held in the low mantissa bits.
  constexpr float kRound = 12582912.0f;
  const uint32_t lowest = std::bit_cast<uint32_t>(-125.0f);
  auto exp2 = [lowest](float t) {
    t = std::bit_cast<float>(std::min(std::bit_cast<uint32_t>(t), lowest));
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
  };
  float partial[kLanes] = {};
  Eigen::Index i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) {
      const float e = exp2((values[i + lane] - shift) * kLog2e);
      values[i + lane] = e;
      partial[lane] += e;
    }
  }
  float sum = 0;
  for (; i < n; ++i) {
    const float e = exp2((values[i] - shift) * kLog2e);
    values[i] = e;
    sum += e;
  }
  for (float lane_sum : partial) sum += lane_sum;
  return sum;
}

// The working buffers of one thread's query tiles, sized for the largest.
struct TileScratch {
  explicit TileScratch(const AttentionOptions& options)
      : scores(options.query_tile, options.key_tile),
        packed_queries(Eigen::Index{options.query_tile} * options.head_dim),
        packed_probabilities(Eigen::Index{options.query_tile} *
                             options.key_tile),
        acc(options.query_tile, options.head_dim),
        row_max(options.query_tile),
        row_sum(options.query_tile) {}

  RowMatrix scores;
  Eigen::VectorXf packed_queries, packed_probabilities;
  RowMatrix acc;
  ArrayRows row_max, row_sum;
};

// One (head, query tile) of the tiled path: the online softmax of the file
// comment over the key tiles of `keys`, one query row at a time (row max,
// then exp and sum in place while the row is in L1), then P V_j.
// Writes rows q0 .. q0 + q_rows of head `head` into `out_head` [q_rows, d].
void TiledTile(const RowMatrix& qkv, const AttentionOptions& options, int head,
               const PackedKeyTiles& keys, Eigen::Index q0, Eigen::Index q_rows,
               TileScratch& scratch, Eigen::Ref<RowMatrix> out_head) {
  const int d = options.head_dim;
  const Eigen::Index tokens = qkv.rows();
  const Eigen::Index ld = scratch.scores.cols();
  // The scale is folded into the packed Q: (Q s) K^T equals (Q K^T) s up to
  // rounding, and exactly so for DINO's power-of-two scale 0.125.
  float* packed_queries = scratch.packed_queries.data();
  PackRhs()(
      packed_queries,
      ColMajorMapper(HeadSlice(qkv, 0, head, d, q0, q_rows).data(), qkv.cols()),
      d, q_rows);
  scratch.packed_queries.head(q_rows * d) *= options.scale;
  auto acc = scratch.acc.topRows(q_rows);
  acc.setZero();
  scratch.row_max.head(q_rows).setConstant(
      -std::numeric_limits<float>::infinity());
  scratch.row_sum.head(q_rows).setZero();
  for (int64_t tile = 0; tile < keys.num_tiles(); ++tile) {
    const Eigen::Index k0 = tile * options.key_tile;
    const Eigen::Index k_rows =
        std::min<Eigen::Index>(options.key_tile, tokens - k0);
    float* scores = scratch.scores.data();
    scratch.scores.topRows(q_rows).setZero();
    Kernel()(ResultMapper(scores, ld), keys.keys() + tile * keys.stride(),
             packed_queries, k_rows, d, q_rows, 1.0f);
    for (Eigen::Index r = 0; r < q_rows; ++r) {
      float* row = scores + r * ld;
      const float old_max = scratch.row_max[r];
      const float new_max = std::max(
          old_max, Eigen::Map<const Eigen::ArrayXf>(row, k_rows).maxCoeff());
      const float correction = std::exp(old_max - new_max);
      scratch.row_sum[r] = scratch.row_sum[r] * correction +
                           ExpShiftedInPlace(row, k_rows, new_max);
      if (correction != 1.0f) acc.row(r) *= correction;
      scratch.row_max[r] = new_max;
    }
    PackRhs()(scratch.packed_probabilities.data(), ColMajorMapper(scores, ld),
              k_rows, q_rows);
    Kernel()(ResultMapper(acc.data(), d), keys.values() + tile * keys.stride(),
             scratch.packed_probabilities.data(), d, k_rows, q_rows, 1.0f);
  }
  out_head = acc.array().colwise() / scratch.row_sum.head(q_rows);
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
  // The query tile `item` of a head: its first row in `out` and row count.
  auto tile_rows = [&](int64_t item) {
    const Eigen::Index local = (item % q_tiles) * options.query_tile;
    return std::pair(
        local, std::min<Eigen::Index>(options.query_tile, queries - local));
  };
  if (probabilities != nullptr) {
    // Work items are (head, query tile) pairs; each writes a disjoint block
    // of `out` and of `probabilities`, so threads share nothing mutable.
    ParallelFor(options.num_heads * q_tiles, options.num_threads, 1,
                [&](int64_t begin, int64_t end) {
                  for (int64_t item = begin; item < end; ++item) {
                    const int head = static_cast<int>(item / q_tiles);
                    const auto [local, q_rows] = tile_rows(item);
                    FullTile(
                        qkv, options, head, query_begin + local, q_rows,
                        out.block(local, Eigen::Index{head} * d, q_rows, d),
                        probabilities);
                  }
                });
    return;
  }
  if (queries == 0) return;
  // Head by head: pack its K and V tiles (split over the threads), then its
  // query tiles (each writes a disjoint block of `out`).
  PackedKeyTiles keys(qkv.rows(), options);
  for (int head = 0; head < options.num_heads; ++head) {
    ParallelFor(
        keys.num_tiles(), options.num_threads, 1,
        [&](int64_t begin, int64_t end) { keys.Pack(qkv, head, begin, end); });
    ParallelFor(
        q_tiles, options.num_threads, 1, [&](int64_t begin, int64_t end) {
          TileScratch scratch(options);
          for (int64_t item = begin; item < end; ++item) {
            const auto [local, q_rows] = tile_rows(item);
            TiledTile(qkv, options, head, keys, query_begin + local, q_rows,
                      scratch,
                      out.block(local, Eigen::Index{head} * d, q_rows, d));
          }
        });
  }
}

}  // namespace transeg::nn
