// File: core/propagation/propagation_kernel.cc
#include "core/propagation/propagation_kernel.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/nn/parallel.h"

namespace transeg::propagation {
namespace {

// Targets per tile: kTileH rows x kTileW columns of the grid. A tile's
// sources are the union of its targets' windows, (kTileH + 2r) x
// (kTileW + 2r) per context frame: 32 x 40 = 1280 similarities per target at
// r = 12 instead of 625, the price of computing them as one GEMM per tile
// (DINO's dense affinity computes N = 6,240 at 480p/8). Of 4x8, 2x16, 8x8,
// 8x16 and 16x16, 8x16 was fastest both at D = 384 and at the builtin's
// D = 21 (propagation_bench, docs/benchmarks.md).
constexpr int kTileH = 8;
constexpr int kTileW = 16;

// PIL's nearest-neighbour source index: floor((dst + 0.5) * in / out), in
// double as PIL computes it, clamped to the last pixel.
std::vector<int> NearestSourceIndex(int in, int out) {
  std::vector<int> index(out);
  const double scale = static_cast<double>(in) / out;
  for (int i = 0; i < out; ++i) {
    const int s = static_cast<int>(std::floor((i + 0.5) * scale));
    index[i] = std::min(s, in - 1);
  }
  return index;
}

// Bilinear taps of PyTorch's upsample_bilinear2d (align_corners=False,
// scale given): src = (dst + 0.5) / scale - 0.5 clamped at 0.
struct LinearTap {
  int i0 = 0;
  int i1 = 0;
  float l0 = 1.0f;
  float l1 = 0.0f;
};

std::vector<LinearTap> BilinearTaps(int in, int out, int factor) {
  std::vector<LinearTap> taps(out);
  const float scale = 1.0f / static_cast<float>(factor);
  for (int d = 0; d < out; ++d) {
    float src = scale * (d + 0.5f) - 0.5f;
    if (src < 0.0f) src = 0.0f;
    LinearTap& t = taps[d];
    t.i0 = static_cast<int>(src);
    t.i1 = t.i0 + (t.i0 < in - 1 ? 1 : 0);
    t.l1 = src - static_cast<float>(t.i0);
    t.l0 = 1.0f - t.l1;
  }
  return taps;
}

// The k largest values seen so far, descending; values_[k-1] is the
// threshold a new value must beat.
class TopK {
 public:
  explicit TopK(int k) : k_(k) { Reset(); }

  void Reset() { values_.assign(k_, -std::numeric_limits<float>::infinity()); }

  void Offer(float v) {
    if (v <= values_[k_ - 1]) {
      // Equal to the current k-th: the k-th value is unchanged either way.
      return;
    }
    int i = k_ - 1;
    while (i > 0 && values_[i - 1] < v) {
      values_[i] = values_[i - 1];
      --i;
    }
    values_[i] = v;
  }

  // The k-th largest value counting repeats (torch.topk(...).values.min()).
  float kth() const { return values_[k_ - 1]; }

 private:
  int k_;
  std::vector<float> values_;
};

// A source at or above the running k-th similarity: its cosine and its row
// in the tile's gathered keys.
struct Candidate {
  float value;
  int index;
};

// The buffers of one thread's tiles, kept per thread and reused across
// calls: a frame's similarities are several MB (128 targets x 9 context
// frames x 1280 sources, 5.9 MB at 480p), and a fresh allocation per frame
// made the kernel fault its pages in again whenever glibc had returned them
// between frames (a server worker's arena does; docs/benchmarks.md "Live").
// The matrices are views of buffers that grow and never shrink: a tile's
// size differs at the grid's edges, and an Eigen matrix reallocates on every
// change of size.
struct TileScratch {
  std::vector<float> queries;
  std::vector<float> keys;
  std::vector<float> sims;
  std::vector<Candidate> candidates;
  std::vector<float> weights;
  std::vector<const float*> sources;
};

// A rows x cols row-major view of `buffer`, which grows to hold it.
Eigen::Map<nn::RowMatrix> View(std::vector<float>& buffer, Eigen::Index rows,
                               Eigen::Index cols) {
  const size_t size = static_cast<size_t>(rows * cols);
  if (buffer.size() < size) buffer.resize(size);
  return Eigen::Map<nn::RowMatrix>(buffer.data(), rows, cols);
}

}  // namespace

absl::Status ValidatePropagationOptions(const PropagationOptions& options) {
  if (options.topk < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("propagation: topk ", options.topk, " must be >= 1"));
  }
  if (options.n_last_frames < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: n_last_frames ", options.n_last_frames, " must be >= 0"));
  }
  if (options.neighborhood < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: neighborhood ", options.neighborhood, " must be >= 0"));
  }
  if (!(options.temperature > 0.0f)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: temperature ", options.temperature, " must be > 0"));
  }
  if (options.num_threads < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "propagation: num_threads ", options.num_threads, " must be >= 1"));
  }
  return absl::OkStatus();
}

nn::RowMatrix L2NormalizeRows(const nn::RowMatrix& features) {
  nn::RowMatrix out(features.rows(), features.cols());
  for (Eigen::Index r = 0; r < features.rows(); ++r) {
    const float norm = std::max(features.row(r).norm(), 1e-12f);
    out.row(r) = features.row(r) / norm;
  }
  return out;
}

cv::Mat ResizeLabelsNearest(const cv::Mat& labels, cv::Size size) {
  const std::vector<int> sx = NearestSourceIndex(labels.cols, size.width);
  const std::vector<int> sy = NearestSourceIndex(labels.rows, size.height);
  cv::Mat out(size, CV_8UC1);
  for (int y = 0; y < size.height; ++y) {
    const uint8_t* src = labels.ptr<uint8_t>(sy[y]);
    uint8_t* dst = out.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) dst[x] = src[sx[x]];
  }
  return out;
}

nn::RowMatrix OneHot(const cv::Mat& grid_labels,
                     const std::vector<int>& class_ids) {
  std::array<int, 256> channel_of;
  channel_of.fill(-1);
  for (size_t c = 0; c < class_ids.size(); ++c) {
    channel_of[class_ids[c] & 255] = static_cast<int>(c);
  }
  nn::RowMatrix soft = nn::RowMatrix::Zero(
      static_cast<Eigen::Index>(grid_labels.rows) * grid_labels.cols,
      static_cast<Eigen::Index>(class_ids.size()));
  for (int y = 0; y < grid_labels.rows; ++y) {
    const uint8_t* row = grid_labels.ptr<uint8_t>(y);
    for (int x = 0; x < grid_labels.cols; ++x) {
      const int c = channel_of[row[x]];
      if (c >= 0)
        soft(static_cast<Eigen::Index>(y) * grid_labels.cols + x, c) = 1.0f;
    }
  }
  return soft;
}

absl::StatusOr<nn::RowMatrix> PropagateSoftLabels(
    const nn::RowMatrix& target, int grid_h, int grid_w,
    const std::vector<const ContextFrame*>& context,
    const PropagationOptions& options) {
  if (absl::Status s = ValidatePropagationOptions(options); !s.ok()) return s;
  const Eigen::Index n = static_cast<Eigen::Index>(grid_h) * grid_w;
  if (grid_h < 1 || grid_w < 1 || target.rows() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("propagation: target has ", target.rows(), " rows for a ",
                     grid_h, "x", grid_w, " grid"));
  }
  if (context.empty()) {
    return absl::InvalidArgumentError("propagation: empty context");
  }
  const Eigen::Index dim = target.cols();
  const Eigen::Index num_classes = context[0]->soft.cols();
  for (size_t m = 0; m < context.size(); ++m) {
    const ContextFrame& f = *context[m];
    if (f.features.rows() != n || f.features.cols() != dim ||
        f.soft.rows() != n || f.soft.cols() != num_classes) {
      return absl::InvalidArgumentError(absl::StrCat(
          "propagation: context frame ", m, " has features ", f.features.rows(),
          "x", f.features.cols(), " and labels ", f.soft.rows(), "x",
          f.soft.cols(), "; expected ", n, "x", dim, " and ", n, "x",
          num_classes));
    }
  }
  const int r = options.neighborhood > 0 ? options.neighborhood
                                         : std::max(grid_h, grid_w);
  const int num_context = static_cast<int>(context.size());
  const int tiles_y = (grid_h + kTileH - 1) / kTileH;
  const int tiles_x = (grid_w + kTileW - 1) / kTileW;
  nn::RowMatrix out = nn::RowMatrix::Zero(n, num_classes);

  nn::ParallelFor(
      static_cast<int64_t>(tiles_y) * tiles_x, options.num_threads, 1,
      [&](int64_t begin, int64_t end) {
        thread_local TileScratch scratch;
        std::vector<Candidate>& candidates = scratch.candidates;
        std::vector<float>& weights = scratch.weights;
        std::vector<const float*>& sources = scratch.sources;
        TopK topk(options.topk);
        for (int64_t tile = begin; tile < end; ++tile) {
          const int ty0 = static_cast<int>(tile / tiles_x) * kTileH;
          const int tx0 = static_cast<int>(tile % tiles_x) * kTileW;
          const int th = std::min(kTileH, grid_h - ty0);
          const int tw = std::min(kTileW, grid_w - tx0);
          const int num_targets = th * tw;
          // Union of the tile's windows.
          const int uy0 = std::max(0, ty0 - r);
          const int uy1 = std::min(grid_h - 1, ty0 + th - 1 + r);
          const int ux0 = std::max(0, tx0 - r);
          const int ux1 = std::min(grid_w - 1, tx0 + tw - 1 + r);
          const int uh = uy1 - uy0 + 1;
          const int uw = ux1 - ux0 + 1;

          Eigen::Map<nn::RowMatrix> queries =
              View(scratch.queries, num_targets, dim);
          for (int t = 0; t < num_targets; ++t) {
            queries.row(t) =
                target.row(static_cast<Eigen::Index>(ty0 + t / tw) * grid_w +
                           tx0 + t % tw);
          }
          // keys row (m * uh + uy) * uw + ux: source (uy0 + uy, ux0 + ux) of
          // frame m, gathered so that one GEMM (queries packed once) gives
          // sims(t, that row) = cosine of target t and that source.
          const int union_size = uh * uw;
          Eigen::Map<nn::RowMatrix> keys =
              View(scratch.keys,
                   static_cast<Eigen::Index>(num_context) * union_size, dim);
          for (int m = 0; m < num_context; ++m) {
            const nn::RowMatrix& f = context[m]->features;
            for (int uy = 0; uy < uh; ++uy) {
              keys.middleRows(
                  static_cast<Eigen::Index>(m) * union_size + uy * uw, uw) =
                  f.middleRows(
                      static_cast<Eigen::Index>(uy0 + uy) * grid_w + ux0, uw);
            }
          }
          Eigen::Map<nn::RowMatrix> sims =
              View(scratch.sims, num_targets, keys.rows());
          sims.noalias() = queries * keys.transpose();
          for (int t = 0; t < num_targets; ++t) {
            const int y = ty0 + t / tw;
            const int x = tx0 + t % tw;
            // The target's own window inside the union.
            const int wy0 = std::max(0, y - r) - uy0;
            const int wy1 = std::min(grid_h - 1, y + r) - uy0;
            const int wx0 = std::max(0, x - r) - ux0;
            const int wx1 = std::min(grid_w - 1, x + r) - ux0;
            const float* row =
                sims.data() + static_cast<Eigen::Index>(t) * sims.cols();
            // One pass: keep every candidate at or above the running k-th
            // largest value; those below the final k-th are dropped after.
            // DINO zeroes affinities below the k-th largest, so sources tied
            // with it survive, as here.
            topk.Reset();
            float kth = topk.kth();
            candidates.clear();
            for (int m = 0; m < num_context; ++m) {
              for (int uy = wy0; uy <= wy1; ++uy) {
                const int base = m * union_size + uy * uw;
                for (int ux = wx0; ux <= wx1; ++ux) {
                  const float v = row[base + ux];
                  if (v < kth) continue;
                  candidates.push_back({v, base + ux});
                  if (v > kth) {
                    topk.Offer(v);
                    kth = topk.kth();
                  }
                }
              }
            }
            // Weights exp(cos / T) (DINO's exp(bmm / 0.1)), normalised.
            weights.clear();
            sources.clear();
            float total = 0.0f;
            for (const Candidate& c : candidates) {
              if (c.value < kth) continue;
              const int m = c.index / union_size;
              const int uy = (c.index % union_size) / uw;
              const int ux = c.index % uw;
              const float w = std::exp(c.value / options.temperature);
              weights.push_back(w);
              total += w;
              sources.push_back(
                  context[m]->soft.data() +
                  (static_cast<Eigen::Index>(uy0 + uy) * grid_w + ux0 + ux) *
                      num_classes);
            }
            float* dst =
                out.data() +
                (static_cast<Eigen::Index>(y) * grid_w + x) * num_classes;
            for (size_t j = 0; j < weights.size(); ++j) {
              const float w = weights[j] / total;
              for (Eigen::Index c = 0; c < num_classes; ++c) {
                dst[c] += w * sources[j][c];
              }
            }
          }
        }
      });
  return out;
}

cv::Mat DecodeSoftLabels(const nn::RowMatrix& soft, int grid_h, int grid_w,
                         int patch_size, cv::Size output_size,
                         const std::vector<int>& class_ids, int num_threads) {
  const int num_classes = static_cast<int>(soft.cols());
  const int up_h = grid_h * patch_size;
  const int up_w = grid_w * patch_size;
  const std::vector<LinearTap> taps_y = BilinearTaps(grid_h, up_h, patch_size);
  const std::vector<LinearTap> taps_x = BilinearTaps(grid_w, up_w, patch_size);
  // Upsampled value of channel c at (Y, X), in the operation order of
  // PyTorch's CPU kernel.
  auto value = [&](const LinearTap& ty, const LinearTap& tx, int c) {
    const float* r0 =
        soft.data() + static_cast<Eigen::Index>(ty.i0) * grid_w * num_classes;
    const float* r1 =
        soft.data() + static_cast<Eigen::Index>(ty.i1) * grid_w * num_classes;
    return ty.l0 * (tx.l0 * r0[tx.i0 * num_classes + c] +
                    tx.l1 * r0[tx.i1 * num_classes + c]) +
           ty.l1 * (tx.l0 * r1[tx.i0 * num_classes + c] +
                    tx.l1 * r1[tx.i1 * num_classes + c]);
  };

  // Pass 1: per-channel min and max of the upsampled map (norm_mask runs on
  // the upsampled map, whose extremes are not the grid's: no output pixel
  // falls on a grid centre when p is even).
  const int chunks = std::max(1, num_threads);
  std::vector<float> mins(static_cast<size_t>(chunks) * num_classes,
                          std::numeric_limits<float>::infinity());
  std::vector<float> maxs(static_cast<size_t>(chunks) * num_classes,
                          -std::numeric_limits<float>::infinity());
  const int64_t rows_per_chunk = (up_h + chunks - 1) / chunks;
  nn::ParallelFor(chunks, num_threads, 1, [&](int64_t begin, int64_t end) {
    for (int64_t k = begin; k < end; ++k) {
      const int y0 = static_cast<int>(k * rows_per_chunk);
      const int y1 = std::min<int>(up_h, static_cast<int>(y0 + rows_per_chunk));
      float* lo = mins.data() + k * num_classes;
      float* hi = maxs.data() + k * num_classes;
      for (int y = y0; y < y1; ++y) {
        for (int x = 0; x < up_w; ++x) {
          for (int c = 0; c < num_classes; ++c) {
            const float v = value(taps_y[y], taps_x[x], c);
            lo[c] = std::min(lo[c], v);
            hi[c] = std::max(hi[c], v);
          }
        }
      }
    }
  });
  // v' = (v - offset) / range, or v' = v * keep for untouched channels.
  std::vector<float> offset(num_classes, 0.0f);
  std::vector<float> range(num_classes, 0.0f);
  std::vector<float> keep(num_classes, 1.0f);
  for (int c = 0; c < num_classes; ++c) {
    float lo = std::numeric_limits<float>::infinity();
    float hi = -std::numeric_limits<float>::infinity();
    for (int k = 0; k < chunks; ++k) {
      lo = std::min(lo, mins[k * num_classes + c]);
      hi = std::max(hi, maxs[k * num_classes + c]);
    }
    // norm_mask: if max > 0: x -= min; x /= max(x). A constant positive
    // channel (0/0 in DINO) is left at 0 here.
    if (hi > 0.0f) {
      offset[c] = lo;
      range[c] = hi - lo;
      keep[c] = 0.0f;
    }
  }
  // Pass 2: argmax (first maximum, as torch.argmax) at the pixels that the
  // PIL-nearest resize to the output size reads.
  const std::vector<int> sy = NearestSourceIndex(up_h, output_size.height);
  const std::vector<int> sx = NearestSourceIndex(up_w, output_size.width);
  cv::Mat labels(output_size, CV_8UC1);
  nn::ParallelFor(
      output_size.height, num_threads, 16, [&](int64_t begin, int64_t end) {
        for (int64_t y = begin; y < end; ++y) {
          uint8_t* dst = labels.ptr<uint8_t>(static_cast<int>(y));
          const LinearTap& ty = taps_y[sy[y]];
          for (int x = 0; x < output_size.width; ++x) {
            const LinearTap& tx = taps_x[sx[x]];
            int best = 0;
            float best_value = -std::numeric_limits<float>::infinity();
            for (int c = 0; c < num_classes; ++c) {
              // DINO divides (x - min) by max(x - min).
              const float u = value(ty, tx, c);
              const float v =
                  range[c] > 0.0f ? (u - offset[c]) / range[c] : u * keep[c];
              if (v > best_value) {
                best_value = v;
                best = c;
              }
            }
            dst[x] = static_cast<uint8_t>(class_ids[best]);
          }
        }
      });
  return labels;
}

float MeanMaxProbability(const nn::RowMatrix& soft) {
  if (soft.rows() == 0 || soft.cols() == 0) return 0.0f;
  return soft.rowwise().maxCoeff().mean();
}

}  // namespace transeg::propagation
