// File: core/vit/vit_model.cc
#include "core/vit/vit_model.h"

#include <algorithm>
#include <barrier>
#include <cmath>
#include <thread>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/nn/attention.h"
#include "core/nn/gelu.h"
#include "core/nn/layer_norm.h"
#include "core/nn/linear.h"
#include "core/nn/parallel.h"
#include "core/nn/resize.h"
#include "core/util/status_macros.h"

namespace transeg::vit {

namespace {

// im2col of the patch embedding: row y * grid_w + x holds patch (y, x) in the
// (channel, ky, kx) order of the flattened conv weight, so the stride-p conv
// becomes one GEMM.
nn::RowMatrix Patches(const ImageTensor& image, int p) {
  const int grid_h = image.height / p;
  const int grid_w = image.width / p;
  nn::RowMatrix patches(static_cast<Eigen::Index>(grid_h) * grid_w, 3 * p * p);
  const size_t plane = static_cast<size_t>(image.height) * image.width;
  for (int gy = 0; gy < grid_h; ++gy) {
    for (int gx = 0; gx < grid_w; ++gx) {
      float* dst =
          patches.row(static_cast<Eigen::Index>(gy) * grid_w + gx).data();
      for (int c = 0; c < 3; ++c) {
        for (int ky = 0; ky < p; ++ky) {
          const float* src = image.values.data() + c * plane +
                             static_cast<size_t>(gy * p + ky) * image.width +
                             static_cast<size_t>(gx) * p;
          std::copy(src, src + p, dst);
          dst += p;
        }
      }
    }
  }
  return patches;
}

// x += branch, or x += gamma * branch with DINOv2's LayerScale (gamma is
// empty without it).
void AddResidual(const nn::RowMatrix& branch, const nn::Vector& gamma,
                 Eigen::Ref<nn::RowMatrix> x) {
  if (gamma.size() == 0) {
    x += branch;
  } else {
    x.array() += branch.array().rowwise() * gamma.transpose().array();
  }
}

// Fewer token rows than this per worker thread and the per-block barrier
// costs more than the split saves.
constexpr Eigen::Index kMinRowsPerWorker = 64;

absl::Status CheckOptions(const ForwardOptions& options, int depth) {
  if (options.num_intermediate_layers < 0 ||
      options.num_intermediate_layers > depth) {
    return absl::InvalidArgumentError(absl::StrCat(
        "num_intermediate_layers ", options.num_intermediate_layers,
        " outside [0, ", depth, "]"));
  }
  if (options.num_threads < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_threads ", options.num_threads, " < 1"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<VitModel>> VitModel::Load(
    const std::filesystem::path& path, const VitLoadOptions& options) {
  auto tensors = ReadWeightFile(path, options);
  if (!tensors.ok()) return tensors.status();
  auto model = [&]() -> absl::StatusOr<std::unique_ptr<VitModel>> {
    TRANSEG_ASSIGN_OR_RETURN(VitWeights weights,
                             VitWeightsFromTensors(*std::move(tensors)));
    if (options.interpolate_offset) {
      weights.config.interpolate_offset = *options.interpolate_offset;
    }
    if (options.interpolate_antialias) {
      weights.config.interpolate_antialias = *options.interpolate_antialias;
    }
    return FromWeights(std::move(weights));
  }();
  if (!model.ok()) {
    return absl::Status(
        model.status().code(),
        absl::StrCat(path.string(), ": ", model.status().message()));
  }
  return model;
}

absl::StatusOr<std::unique_ptr<VitModel>> VitModel::FromTensors(
    io::TensorMap tensors) {
  TRANSEG_ASSIGN_OR_RETURN(VitWeights weights,
                           VitWeightsFromTensors(std::move(tensors)));
  return FromWeights(std::move(weights));
}

absl::StatusOr<std::unique_ptr<VitModel>> VitModel::FromWeights(
    VitWeights weights) {
  TRANSEG_RETURN_IF_ERROR(CheckInterpolationSettings(weights.config));
  return std::unique_ptr<VitModel>(new VitModel(std::move(weights)));
}

nn::RowMatrix VitModel::PositionEmbedding(int grid_h, int grid_w) const {
  const VitConfig& c = weights_.config;
  const int g = c.pos_grid;
  // DINO and DINOv2 return pos_embed untouched only when npatch == N and
  // w == h.
  if (grid_h == g && grid_w == g) return weights_.pos_embed;
  const Eigen::Index d = weights_.pos_embed.cols();
  const nn::RowMatrix grid =
      weights_.pos_embed.bottomRows(weights_.pos_embed.rows() - 1);
  nn::RowMatrix resized;
  if (c.interpolate_antialias) {
    // DINOv2 with registers: size=(H/p, W/p), antialias=True (offset 0).
    nn::BicubicResizeAntialias(grid, g, g, grid_h, grid_w, &resized);
  } else {
    // scale_factor = ((H/p + offset) / M, (W/p + offset) / M), the +0.1 of
    // DINO issue #8; the kernel samples at (dst + 0.5) / scale - 0.5. (An
    // offset of 0 gives the size= form's in/out scale.)
    nn::BicubicResizeScaleFactor(grid, g, g, grid_h, grid_w,
                                 (grid_h + c.interpolate_offset) / g,
                                 (grid_w + c.interpolate_offset) / g, &resized);
  }
  nn::RowMatrix pos(1 + resized.rows(), d);
  pos.row(0) = weights_.pos_embed.row(0);
  pos.bottomRows(resized.rows()) = resized;
  return pos;
}

absl::StatusOr<VitOutput> VitModel::Forward(
    const cv::Mat& image, const ForwardOptions& options) const {
  TRANSEG_ASSIGN_OR_RETURN(
      ImageTensor tensor,
      PreprocessImage(image, weights_.config.patch_size, options.preprocess));
  return ForwardTensor(tensor, options);
}

absl::StatusOr<VitOutput> VitModel::ForwardTensor(
    const ImageTensor& image, const ForwardOptions& options) const {
  const VitConfig& c = weights_.config;
  const int p = c.patch_size;
  TRANSEG_RETURN_IF_ERROR(CheckOptions(options, c.depth));
  if (image.height < p || image.width < p || image.height % p != 0 ||
      image.width % p != 0 ||
      image.values.size() !=
          static_cast<size_t>(3) * image.height * image.width) {
    return absl::InvalidArgumentError(
        absl::StrCat("image tensor of ", image.height, "x", image.width,
                     " with ", image.values.size(),
                     " values is not 3 planes of a positive multiple of ", p));
  }
  VitOutput out;
  out.grid_h = image.height / p;
  out.grid_w = image.width / p;
  const Eigen::Index n = static_cast<Eigen::Index>(out.grid_h) * out.grid_w;
  const Eigen::Index r = c.num_register_tokens;
  const Eigen::Index tokens = 1 + r + n;

  // Tokens: x = [cls; PatchEmbed(img)] + pos_embed (interpolated), then the
  // registers inserted after CLS without a position: [cls; registers;
  // patches] (DINOv2's prepare_tokens_with_masks).
  nn::RowMatrix patch_tokens;
  nn::Linear(Patches(image, p), weights_.patch_embed, options.num_threads,
             &patch_tokens);
  const nn::RowMatrix pos = PositionEmbedding(out.grid_h, out.grid_w);
  nn::RowMatrix x(tokens, c.embed_dim);
  x.row(0) = weights_.cls_token.transpose() + pos.row(0);
  x.middleRows(1, r) = weights_.register_tokens;
  x.bottomRows(n) = patch_tokens + pos.bottomRows(n);

  // Shared across the row workers: the residual stream x (each worker owns a
  // row range), the fused qkv (double-buffered by block parity, see below)
  // and the outputs.
  nn::RowMatrix qkv[2] = {nn::RowMatrix(tokens, 3 * c.embed_dim),
                          nn::RowMatrix(tokens, 3 * c.embed_dim)};
  out.intermediate_layers.assign(options.num_intermediate_layers,
                                 nn::RowMatrix(tokens, c.embed_dim));
  float* probabilities = nullptr;
  if (options.attention) {
    out.attention.emplace();
    out.attention->num_heads = c.num_heads;
    out.attention->num_tokens = static_cast<int>(tokens);
    out.attention->values.assign(
        static_cast<size_t>(c.num_heads) * tokens * tokens, 0.0f);
    probabilities = out.attention->values.data();
  }
  nn::AttentionOptions attention;
  attention.num_heads = c.num_heads;
  attention.head_dim = c.head_dim;
  attention.scale = 1.0f / std::sqrt(static_cast<float>(c.head_dim));

  const int workers = static_cast<int>(std::clamp<Eigen::Index>(
      tokens / kMinRowsPerWorker, 1, options.num_threads));
  std::barrier sync(workers);
  // One worker's share: every step of a block is row-local except attention,
  // which reads all tokens' k and v. So a block needs one barrier, after qkv:
  // block b writes qkv[b % 2] and block b + 1 the other buffer, and no worker
  // can reach block b + 2 (overwriting qkv[b % 2]) before all have passed
  // block b + 1's barrier, i.e. finished block b's attention.
  auto run_rows = [&](Eigen::Index r0, Eigen::Index r1) {
    const Eigen::Index rows = r1 - r0;
    auto x_rows = x.middleRows(r0, rows);
    nn::RowMatrix normed(rows, c.embed_dim), mixed(rows, c.embed_dim),
        projected(rows, c.embed_dim), hidden(rows, c.mlp_hidden);
    for (int b = 0; b < c.depth; ++b) {
      const BlockWeights& w = weights_.blocks[b];
      nn::RowMatrix& block_qkv = qkv[b % 2];
      // x = x + proj(Attention(norm1(x)))
      nn::LayerNorm(x_rows, w.norm1, c.layer_norm_eps, normed);
      nn::LinearInto(normed, w.qkv, block_qkv.middleRows(r0, rows));
      sync.arrive_and_wait();
      nn::SelfAttention(block_qkv, attention, r0, r1, mixed,
                        b + 1 == c.depth ? probabilities : nullptr);
      nn::LinearInto(mixed, w.proj, projected);
      AddResidual(projected, w.ls1, x_rows);
      // x = x + fc2(GELU(fc1(norm2(x))))
      nn::LayerNorm(x_rows, w.norm2, c.layer_norm_eps, normed);
      nn::LinearInto(normed, w.fc1, hidden);
      nn::GeluInPlace(hidden);
      nn::LinearInto(hidden, w.fc2, projected);
      AddResidual(projected, w.ls2, x_rows);
      const int layer = b - (c.depth - options.num_intermediate_layers);
      if (layer >= 0) {
        nn::LayerNorm(x_rows, weights_.norm, c.layer_norm_eps,
                      out.intermediate_layers[layer].middleRows(r0, rows));
      }
    }
    nn::LayerNorm(x_rows, weights_.norm, c.layer_norm_eps, x_rows);
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < workers; ++t) {
    threads.emplace_back(run_rows, t * tokens / workers,
                         (t + 1) * tokens / workers);
  }
  run_rows(0, tokens / workers);
  for (std::thread& t : threads) t.join();

  out.cls_token = x.row(0).transpose();
  out.register_tokens = x.middleRows(1, r);
  out.patch_tokens = x.bottomRows(n);
  return out;
}

absl::StatusOr<std::vector<VitOutput>> VitModel::ForwardBatch(
    const std::vector<cv::Mat>& images, const ForwardOptions& options) const {
  TRANSEG_RETURN_IF_ERROR(CheckOptions(options, weights_.config.depth));
  std::vector<absl::StatusOr<VitOutput>> results(images.size());
  ForwardOptions per_frame = options;
  per_frame.num_threads = 1;
  nn::ParallelFor(static_cast<int64_t>(images.size()), options.num_threads, 1,
                  [&](int64_t begin, int64_t end) {
                    for (int64_t i = begin; i < end; ++i) {
                      results[i] = Forward(images[i], per_frame);
                    }
                  });
  std::vector<VitOutput> outputs;
  outputs.reserve(images.size());
  for (size_t i = 0; i < results.size(); ++i) {
    if (!results[i].ok()) {
      return absl::Status(
          results[i].status().code(),
          absl::StrCat("frame ", i, ": ", results[i].status().message()));
    }
    outputs.push_back(*std::move(results[i]));
  }
  return outputs;
}

}  // namespace transeg::vit
