// File: core/nn/attention.cc
#include "core/nn/attention.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "core/nn/exp_non_positive.h"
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
// query tile, the scaled Q is packed without a copy, and the softmax writes
// P straight into the kernel's packed layout. Queries are the rows of both
// products, in Eigen's column-major terms
//   S [queries, keys] = Q_i [queries, d] * K_j^T [d, keys],
//   O [queries, d] += P [queries, keys] * V_j [keys, d].
// P and O run over the tile's queries padded to whole row panels of the
// kernel (kPanel = GemmTraits::mr: 8 floats with SSE, 16 with AVX, 24 with
// AVX2 and FMA, 48 with AVX-512), whose packed lhs layout is then panel by
// panel, key by key, kPanel contiguous queries (gemm_pack_lhs, column-major,
// "pack 3 packets" or "pack 2 packets"). Padding rows compute finite values
// nobody reads. The kernel accumulates (C += A B), so S must be zero before
// each product: the softmax zeroes it as it reads it.
namespace gemm = Eigen::internal;
using GemmTraits = gemm::gebp_traits<float, float>;
constexpr int kPanel = GemmTraits::mr;
static_assert(kPanel == 3 * GemmTraits::LhsProgress ||
                  kPanel == 2 * GemmTraits::LhsProgress,
              "the packed P layout assumes Eigen's 2- or 3-packet lhs panels");
using RowMajorMapper =
    gemm::const_blas_data_mapper<float, Eigen::Index, Eigen::RowMajor>;
using ColMajorMapper =
    gemm::const_blas_data_mapper<float, Eigen::Index, Eigen::ColMajor>;
using ResultMapper =
    gemm::blas_data_mapper<float, Eigen::Index, Eigen::ColMajor>;
using PackQueries =
    gemm::gemm_pack_lhs<float, Eigen::Index, RowMajorMapper, kPanel,
                        GemmTraits::LhsProgress, GemmTraits::LhsPacket4Packing,
                        Eigen::RowMajor>;
template <typename Mapper, int StorageOrder>
using PackRhs = gemm::gemm_pack_rhs<float, Eigen::Index, Mapper, GemmTraits::nr,
                                    StorageOrder>;
using Kernel = gemm::gebp_kernel<float, float, Eigen::Index, ResultMapper,
                                 kPanel, GemmTraits::nr>;
// Packed blocks start on a 64-byte boundary (the kernel loads them aligned).
constexpr Eigen::Index kPackAlign = 16;

Eigen::Index RoundUp(Eigen::Index n, Eigen::Index multiple) {
  return (n + multiple - 1) / multiple * multiple;
}

// K_j^T and V_j of one head for every key tile, in the kernel's packed rhs
// layout; tile j starts at j * stride() floats of keys() and values().
class PackedKeyTiles {
 public:
  PackedKeyTiles(Eigen::Index tokens, const AttentionOptions& options)
      : tokens_(tokens),
        key_tile_(options.key_tile),
        d_(options.head_dim),
        stride_(RoundUp(Eigen::Index{options.key_tile} * d_, kPackAlign)),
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
      // K_j^T [d, keys] is K_j read column-major; V_j [keys, d] row-major.
      PackRhs<ColMajorMapper, Eigen::ColMajor>()(
          keys_.data() + tile * stride_,
          ColMajorMapper(HeadSlice(qkv, 1, head, d_, k0, rows).data(),
                         qkv.cols()),
          d_, rows);
      PackRhs<RowMajorMapper, Eigen::RowMajor>()(
          values_.data() + tile * stride_,
          RowMajorMapper(HeadSlice(qkv, 2, head, d_, k0, rows).data(),
                         qkv.cols()),
          rows, d_);
    }
  }

 private:
  Eigen::Index tokens_, key_tile_, d_, stride_;
  int64_t num_tiles_;
  Eigen::VectorXf keys_, values_;
};

using PanelArray = Eigen::Array<float, kPanel, 1>;

// The softmax step of one key tile for one panel of kPanel queries: `scores`
// holds their k_rows columns (stride ld). Raises `max` to the tile's row
// maxima, writes P = exp(S - max) to `packed` (the panel's block of the
// packed lhs), returns the row sums of P in `sum` and zeroes the scores.
// The loops over a panel's lanes are what the compiler vectorises.
void PanelSoftmax(float* scores, Eigen::Index ld, Eigen::Index k_rows,
                  float* packed, PanelArray& max, PanelArray& sum) {
  for (Eigen::Index k = 0; k < k_rows; ++k) {
    max = max.max(Eigen::Map<const PanelArray>(scores + k * ld));
  }
  // Sums over blocks of kSumBlock keys, then over blocks: the rounding error
  // grows with kSumBlock + k_rows / kSumBlock, not with k_rows.
  constexpr Eigen::Index kSumBlock = 16;
  float shift[kPanel], total[kPanel] = {};
  for (int lane = 0; lane < kPanel; ++lane) shift[lane] = max[lane];
  for (Eigen::Index k0 = 0; k0 < k_rows; k0 += kSumBlock) {
    float block[kPanel] = {};
    for (Eigen::Index k = k0; k < std::min(k0 + kSumBlock, k_rows); ++k) {
      float* column = scores + k * ld;
      for (int lane = 0; lane < kPanel; ++lane) {
        const float e = ExpNonPositive(column[lane] - shift[lane]);
        column[lane] = 0.0f;
        packed[k * kPanel + lane] = e;
        block[lane] += e;
      }
    }
    for (int lane = 0; lane < kPanel; ++lane) total[lane] += block[lane];
  }
  for (int lane = 0; lane < kPanel; ++lane) sum[lane] = total[lane];
}

using ColMatrix = Eigen::MatrixXf;

// The working buffers of one thread's query tiles, sized for the largest
// (padded to whole panels). `scores` stays zero between uses.
struct TileScratch {
  explicit TileScratch(const AttentionOptions& options)
      : padded_tile(RoundUp(options.query_tile, kPanel)),
        scores(ColMatrix::Zero(padded_tile, options.key_tile)),
        packed_queries(padded_tile * options.head_dim),
        packed_probabilities(padded_tile * options.key_tile),
        acc(padded_tile, options.head_dim),
        row_max(padded_tile),
        row_sum(padded_tile),
        tile_max(padded_tile),
        tile_sum(padded_tile) {}

  Eigen::Index padded_tile;
  ColMatrix scores;
  Eigen::VectorXf packed_queries, packed_probabilities;
  ColMatrix acc;
  ArrayRows row_max, row_sum, tile_max, tile_sum;
};

// One (head, query tile) of the tiled path: the online softmax of the file
// comment over the key tiles of `keys`, elementwise over the tile's queries.
// Writes rows q0 .. q0 + q_rows of head `head` into `out_head` [q_rows, d].
void TiledTile(const RowMatrix& qkv, const AttentionOptions& options, int head,
               const PackedKeyTiles& keys, Eigen::Index q0, Eigen::Index q_rows,
               TileScratch& scratch, Eigen::Ref<RowMatrix> out_head) {
  const int d = options.head_dim;
  const Eigen::Index tokens = qkv.rows();
  const Eigen::Index ld = scratch.padded_tile;
  const Eigen::Index padded = RoundUp(q_rows, kPanel);
  // The scale is folded into the packed Q: (Q s) K^T equals (Q K^T) s up to
  // rounding, and exactly so for DINO's power-of-two scale 0.125.
  float* packed_queries = scratch.packed_queries.data();
  PackQueries()(
      packed_queries,
      RowMajorMapper(HeadSlice(qkv, 0, head, d, q0, q_rows).data(), qkv.cols()),
      d, q_rows);
  scratch.packed_queries.head(q_rows * d) *= options.scale;
  auto acc = scratch.acc.topRows(padded);
  acc.setZero();
  auto row_max = scratch.row_max.head(padded);
  auto row_sum = scratch.row_sum.head(padded);
  auto tile_max = scratch.tile_max.head(padded);
  auto tile_sum = scratch.tile_sum.head(padded);
  row_max.setConstant(-std::numeric_limits<float>::infinity());
  row_sum.setZero();
  float* scores = scratch.scores.data();
  float* packed_probabilities = scratch.packed_probabilities.data();
  for (int64_t tile = 0; tile < keys.num_tiles(); ++tile) {
    const Eigen::Index k_rows = std::min<Eigen::Index>(
        options.key_tile, tokens - tile * options.key_tile);
    Kernel()(ResultMapper(scores, ld), packed_queries,
             keys.keys() + tile * keys.stride(), q_rows, d, k_rows, 1.0f);
    for (Eigen::Index panel = 0; panel < padded; panel += kPanel) {
      PanelArray max = row_max.segment<kPanel>(panel);
      PanelArray sum;
      PanelSoftmax(scores + panel, ld, k_rows,
                   packed_probabilities + panel * k_rows, max, sum);
      tile_max.segment<kPanel>(panel) = max;
      tile_sum.segment<kPanel>(panel) = sum;
    }
    // Where the maximum grew, rescale what the earlier tiles summed.
    const ArrayRows correction = (row_max - tile_max).exp();
    row_sum = row_sum * correction + tile_sum;
    acc.array().colwise() *= correction;
    row_max = tile_max;
    Kernel()(ResultMapper(acc.data(), ld), packed_probabilities,
             keys.values() + tile * keys.stride(), padded, k_rows, d, 1.0f);
  }
  out_head = acc.topRows(q_rows).array().colwise() / row_sum.head(q_rows);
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
