// File: core/vit/vit_config.cc
#include "core/vit/vit_config.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/vit/preprocess.h"

namespace transeg::vit {

namespace {

// A bound far above any real ViT; keeps a hostile "blocks.99999999" name from
// turning into a huge allocation before the missing-tensor check rejects it.
constexpr int kMaxDepth = 256;
// Likewise for register tokens (the official models have 4).
constexpr int kMaxRegisters = 64;

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ","), "]");
}

absl::StatusOr<const io::Tensor*> Find(const io::TensorMap& tensors,
                                       const std::string& name) {
  auto it = tensors.find(name);
  if (it == tensors.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("missing tensor ", name,
                     ": cannot infer the ViT architecture without it"));
  }
  return &it->second;
}

absl::Status BadShape(const std::string& name, const io::Tensor& t,
                      const std::string& expected) {
  return absl::InvalidArgumentError(absl::StrCat("tensor ", name, " has shape ",
                                                 ShapeString(t.shape),
                                                 ", expected ", expected));
}

}  // namespace

std::array<float, 3> VitConfig::VideoStd() const {
  return layer_scale ? kImageNetStd : kDavisStd;
}

std::string VitConfig::Name() const {
  if (layer_scale) {
    const char* size = nullptr;
    if (mlp_hidden == 4 * embed_dim && patch_size == 14 &&
        (num_register_tokens == 0 || num_register_tokens == 4)) {
      if (embed_dim == 384 && depth == 12) size = "s";
      if (embed_dim == 768 && depth == 12) size = "b";
      if (embed_dim == 1024 && depth == 24) size = "l";
    }
    if (size != nullptr) {
      return absl::StrCat("dinov2_vit", size, "14",
                          num_register_tokens == 4 ? "_reg" : "");
    }
    return absl::StrCat("dinov2(dim=", embed_dim, ",depth=", depth,
                        ",heads=", num_heads,
                        ",registers=", num_register_tokens, ")/", patch_size);
  }
  const char* official = nullptr;
  if (depth == 12 && mlp_hidden == 4 * embed_dim) {
    if (embed_dim == 192) official = "vit_tiny";
    if (embed_dim == 384) official = "vit_small";
    if (embed_dim == 768) official = "vit_base";
  }
  if (official != nullptr) return absl::StrCat(official, "/", patch_size);
  return absl::StrCat("vit(dim=", embed_dim, ",depth=", depth,
                      ",heads=", num_heads, ")/", patch_size);
}

absl::StatusOr<VitConfig> InferVitConfig(const io::TensorMap& dino_named) {
  VitConfig config;
  const io::Tensor* cls;
  {
    auto found = Find(dino_named, "cls_token");
    if (!found.ok()) return found.status();
    cls = *found;
  }
  if (cls->shape.size() != 3 || cls->shape[0] != 1 || cls->shape[1] != 1 ||
      cls->shape[2] <= 0 || cls->shape[2] % config.head_dim != 0) {
    return BadShape("cls_token", *cls,
                    "[1,1,D] with D a positive multiple of 64");
  }
  const int64_t dim = cls->shape[2];
  config.embed_dim = static_cast<int>(dim);
  config.num_heads = config.embed_dim / config.head_dim;

  auto patch = Find(dino_named, "patch_embed.proj.weight");
  if (!patch.ok()) return patch.status();
  const std::vector<int64_t>& ps = (*patch)->shape;
  if (ps.size() != 4 || ps[0] != dim || ps[1] != 3 || ps[2] != ps[3] ||
      ps[2] <= 0 || ps[2] > 64) {
    return BadShape("patch_embed.proj.weight", **patch,
                    absl::StrCat("[", dim, ",3,p,p] with 1 <= p <= 64"));
  }
  config.patch_size = static_cast<int>(ps[2]);

  auto pos = Find(dino_named, "pos_embed");
  if (!pos.ok()) return pos.status();
  const std::vector<int64_t>& qs = (*pos)->shape;
  const int64_t grid = qs.size() == 3 && qs[1] > 1
                           ? static_cast<int64_t>(std::llround(
                                 std::sqrt(static_cast<double>(qs[1] - 1))))
                           : 0;
  if (qs.size() != 3 || qs[0] != 1 || qs[2] != dim ||
      grid * grid != qs[1] - 1) {
    return BadShape("pos_embed", **pos,
                    absl::StrCat("[1,1+g*g,", dim, "] (a square grid)"));
  }
  config.pos_grid = static_cast<int>(grid);

  // Depth: one more than the largest block index (gaps are reported as
  // missing tensors by the weight loader).
  int depth = 0;
  for (const auto& [name, tensor] : dino_named) {
    if (name.rfind("blocks.", 0) != 0) continue;
    const size_t dot = name.find('.', 7);
    int index = 0;
    if (dot == std::string::npos ||
        !absl::SimpleAtoi(absl::string_view(name).substr(7, dot - 7), &index) ||
        index < 0 || index >= kMaxDepth) {
      return absl::InvalidArgumentError(absl::StrCat(
          "unknown tensor ", name, ": block index is not an integer in [0, ",
          kMaxDepth, ")"));
    }
    depth = std::max(depth, index + 1);
  }
  if (depth == 0) {
    return absl::InvalidArgumentError(
        "no transformer blocks (blocks.N.* tensors) among the weights");
  }
  config.depth = depth;

  auto fc1 = Find(dino_named, "blocks.0.mlp.fc1.weight");
  if (!fc1.ok()) return fc1.status();
  const std::vector<int64_t>& fs = (*fc1)->shape;
  if (fs.size() != 2 || fs[1] != dim || fs[0] <= 0) {
    return BadShape("blocks.0.mlp.fc1.weight", **fc1,
                    absl::StrCat("[H,", dim, "]"));
  }
  config.mlp_hidden = static_cast<int>(fs[0]);

  config.layer_scale = dino_named.count("blocks.0.ls1.gamma") != 0;
  auto registers = dino_named.find("register_tokens");
  if (registers != dino_named.end()) {
    const std::vector<int64_t>& rs = registers->second.shape;
    if (rs.size() != 3 || rs[0] != 1 || rs[1] < 1 || rs[1] > kMaxRegisters ||
        rs[2] != dim) {
      return BadShape(
          "register_tokens", registers->second,
          absl::StrCat("[1,R,", dim, "] with 1 <= R <= ", kMaxRegisters));
    }
    config.num_register_tokens = static_cast<int>(rs[1]);
    // dinov2/hub/backbones.py: every *_reg model sets
    // interpolate_antialias=True, interpolate_offset=0.0.
    config.interpolate_offset = 0.0;
    config.interpolate_antialias = true;
  }
  return config;
}

absl::Status CheckInterpolationSettings(const VitConfig& config) {
  const double offset = config.interpolate_offset;
  if (!(offset >= 0.0 && offset < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("interpolate_offset ", offset, " is outside [0, 1)"));
  }
  if (config.interpolate_antialias && offset != 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "interpolate_antialias with interpolate_offset ", offset,
        " is not supported: with antialias the offset must be 0 (as every "
        "DINOv2 hub model with antialias has it)"));
  }
  return absl::OkStatus();
}

}  // namespace transeg::vit
