// File: core/vit/vit_weights.cc
#include "core/vit/vit_weights.h"

#include <array>
#include <cstdint>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/io/dtype.h"
#include "core/io/safetensors.h"
#include "core/io/torch_checkpoint.h"
#include "core/util/status_macros.h"

namespace transeg::vit {

namespace {

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ","), "]");
}

// Strips `prefix` from the front of *name; true if it was there.
bool Consume(absl::string_view prefix, absl::string_view* name) {
  if (!absl::StartsWith(*name, prefix)) return false;
  name->remove_prefix(prefix.size());
  return true;
}

// Splits "N.rest" into the block index N (decimal digits) and "rest".
bool SplitBlockIndex(absl::string_view name, std::string* index,
                     absl::string_view* rest) {
  const size_t dot = name.find('.');
  if (dot == 0 || dot == absl::string_view::npos) return false;
  for (char c : name.substr(0, dot)) {
    if (c < '0' || c > '9') return false;
  }
  *index = std::string(name.substr(0, dot));
  *rest = name.substr(dot + 1);
  return true;
}

bool IsWeightOrBias(absl::string_view suffix) {
  return suffix == "weight" || suffix == "bias";
}

// The sub-layers of a DINO block whose parameters are "<name>.weight" and
// "<name>.bias".
constexpr std::array<absl::string_view, 6> kDinoBlockLayers = {
    "norm1", "attn.qkv", "attn.proj", "norm2", "mlp.fc1", "mlp.fc2"};

// Hugging Face ViTLayer and Dinov2Layer sub-layer -> DINO sub-layer.
// query/key/value map to the transient names attn.q / attn.k / attn.v,
// merged afterwards.
constexpr std::array<std::pair<absl::string_view, absl::string_view>, 12>
    kHfBlockLayers = {{{"layernorm_before", "norm1"},
                       {"attention.attention.query", "attn.q"},
                       {"attention.attention.key", "attn.k"},
                       {"attention.attention.value", "attn.v"},
                       {"attention.output.dense", "attn.proj"},
                       {"layernorm_after", "norm2"},
                       {"intermediate.dense", "mlp.fc1"},
                       {"output.dense", "mlp.fc2"},
                       // Dinov2Layer keeps DINOv2's own sub-layer names.
                       {"norm1", "norm1"},
                       {"norm2", "norm2"},
                       {"mlp.fc1", "mlp.fc1"},
                       {"mlp.fc2", "mlp.fc2"}}};

// DINOv2's LayerScale: Hugging Face Dinov2LayerScale -> DINOv2 (the whole
// parameter name after "blocks.N.").
constexpr std::array<std::pair<absl::string_view, absl::string_view>, 2>
    kLayerScales = {{{"layer_scale1.lambda1", "ls1.gamma"},
                     {"layer_scale2.lambda1", "ls2.gamma"}}};

// The SwiGLU feed-forward of DINOv2 ViT-g: SwiGLUFFNFused's w12 / w3, Hugging
// Face Dinov2SwiGLUFFN's weights_in / weights_out.
constexpr std::array<absl::string_view, 4> kSwiGluLayers = {
    "mlp.w12.", "mlp.w3.", "mlp.weights_in.", "mlp.weights_out."};

// Maps a file's tensor name to DINO's, std::nullopt for the heads that are
// not part of the backbone.
absl::StatusOr<std::optional<std::string>> DinoName(
    const std::string& original) {
  absl::string_view name = original;
  // Full checkpoints nest the backbone as "module.backbone.*" (student) or
  // "backbone.*" (teacher); ViTForImageClassification uses "vit.*",
  // Dinov2(WithRegisters)ForImageClassification "dinov2.*" /
  // "dinov2_with_registers.*".
  while (Consume("module.", &name) || Consume("backbone.", &name) ||
         Consume("vit.", &name) || Consume("dinov2.", &name) ||
         Consume("dinov2_with_registers.", &name)) {
  }
  if (absl::StartsWith(name, "head.") || absl::StartsWith(name, "pooler.") ||
      absl::StartsWith(name, "classifier.")) {
    return std::optional<std::string>();
  }
  if (name == "cls_token" || name == "pos_embed" || name == "register_tokens" ||
      name == "mask_token" || name == "patch_embed.proj.weight" ||
      name == "patch_embed.proj.bias" || name == "norm.weight" ||
      name == "norm.bias") {
    return std::optional<std::string>(std::string(name));
  }
  std::string index;
  absl::string_view rest;
  absl::string_view block_name = name;
  const bool dino_block = Consume("blocks.", &block_name);
  const bool hf_block = !dino_block && Consume("encoder.layer.", &block_name);
  if ((dino_block || hf_block) && SplitBlockIndex(block_name, &index, &rest)) {
    for (absl::string_view swiglu : kSwiGluLayers) {
      if (absl::StartsWith(rest, swiglu)) {
        return absl::UnimplementedError(absl::StrCat(
            "tensor ", original,
            " belongs to a SwiGLU feed-forward (DINOv2 ViT-g's mlp.w12/mlp.w3"
            "): not supported, transeg's ViT has the GELU MLP "
            "(mlp.fc1/mlp.fc2) only"));
      }
    }
    for (const auto& [hf, dino] : kLayerScales) {
      if (rest == (hf_block ? hf : dino)) {
        return std::optional<std::string>(
            absl::StrCat("blocks.", index, ".", dino));
      }
    }
    if (dino_block) {
      for (absl::string_view layer : kDinoBlockLayers) {
        absl::string_view suffix = rest;
        if (Consume(layer, &suffix) && Consume(".", &suffix) &&
            IsWeightOrBias(suffix)) {
          return std::optional<std::string>(std::string(name));
        }
      }
    } else {
      for (const auto& [hf, dino] : kHfBlockLayers) {
        absl::string_view suffix = rest;
        if (Consume(hf, &suffix) && Consume(".", &suffix) &&
            IsWeightOrBias(suffix)) {
          return std::optional<std::string>(
              absl::StrCat("blocks.", index, ".", dino, ".", suffix));
        }
      }
    }
  }
  // Hugging Face ViTModel and Dinov2Model embeddings and final norm.
  if (name == "embeddings.cls_token") {
    return std::optional<std::string>("cls_token");
  }
  if (name == "embeddings.position_embeddings") {
    return std::optional<std::string>("pos_embed");
  }
  if (name == "embeddings.register_tokens") {
    return std::optional<std::string>("register_tokens");
  }
  if (name == "embeddings.mask_token") {
    return std::optional<std::string>("mask_token");
  }
  absl::string_view suffix = name;
  if (Consume("embeddings.patch_embeddings.projection.", &suffix) &&
      IsWeightOrBias(suffix)) {
    return std::optional<std::string>(
        absl::StrCat("patch_embed.proj.", suffix));
  }
  suffix = name;
  if (Consume("layernorm.", &suffix) && IsWeightOrBias(suffix)) {
    return std::optional<std::string>(absl::StrCat("norm.", suffix));
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown tensor ", original,
                   ": not a DINO, DINOv2 or Hugging Face ViT backbone "
                   "parameter"));
}

bool IsFloat(io::DType dtype) {
  return dtype == io::DType::kF32 || dtype == io::DType::kF16 ||
         dtype == io::DType::kBF16 || dtype == io::DType::kF64;
}

// Tensors under DINO names, with the name each had in the file (for errors).
struct Renamed {
  io::TensorMap tensors;
  std::map<std::string, std::string> file_name;
};

// "blocks.3.mlp.fc1.weight" or, when the file named it differently,
// "blocks.3.mlp.fc1.weight (encoder.layer.3.intermediate.dense.weight in the
// file)".
std::string Describe(const Renamed& renamed, const std::string& dino) {
  auto it = renamed.file_name.find(dino);
  if (it == renamed.file_name.end() || it->second == dino) return dino;
  return absl::StrCat(dino, " (", it->second, " in the file)");
}

// Checks presence, dtype, value count and shape of `dino` in `renamed`.
absl::Status CheckTensor(const Renamed& renamed, const std::string& dino,
                         const std::vector<int64_t>& expected) {
  auto it = renamed.tensors.find(dino);
  if (it == renamed.tensors.end()) {
    return absl::InvalidArgumentError(absl::StrCat("missing tensor ", dino,
                                                   " (expected shape ",
                                                   ShapeString(expected), ")"));
  }
  const io::Tensor& t = it->second;
  if (!IsFloat(t.stored_dtype)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tensor ", Describe(renamed, dino), " has dtype ",
        io::DTypeName(t.stored_dtype), ", expected a floating-point type"));
  }
  if (t.shape != expected) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tensor ", Describe(renamed, dino), " has shape ", ShapeString(t.shape),
        ", expected ", ShapeString(expected)));
  }
  if (static_cast<int64_t>(t.values.size()) != t.NumElements()) {
    return absl::DataLossError(
        absl::StrCat("tensor ", Describe(renamed, dino), " holds ",
                     t.values.size(), " values but its shape ",
                     ShapeString(t.shape), " needs ", t.NumElements()));
  }
  return absl::OkStatus();
}

absl::StatusOr<Renamed> Rename(io::TensorMap tensors) {
  Renamed out;
  for (auto& [name, tensor] : tensors) {
    TRANSEG_ASSIGN_OR_RETURN(std::optional<std::string> dino, DinoName(name));
    if (!dino) continue;
    auto [it, inserted] = out.file_name.emplace(*dino, name);
    if (!inserted) {
      return absl::InvalidArgumentError(
          absl::StrCat("tensors ", it->second, " and ", name,
                       " are the same parameter ", *dino));
    }
    out.tensors.emplace(*dino, std::move(tensor));
  }
  // Merge Hugging Face's separate query/key/value into DINO's fused qkv
  // (rows [q | k | v], dino.md §2). Their width comes from the CLS token.
  std::set<std::string> merge_blocks;  // "blocks.N." prefixes
  for (const auto& [dino, file] : out.file_name) {
    for (absl::string_view part : {".attn.q.", ".attn.k.", ".attn.v."}) {
      const size_t at = dino.find(std::string(part));
      if (at != std::string::npos) merge_blocks.insert(dino.substr(0, at + 1));
    }
  }
  if (merge_blocks.empty()) return out;
  auto cls = out.tensors.find("cls_token");
  if (cls == out.tensors.end() || cls->second.shape.size() != 3) {
    return absl::InvalidArgumentError(
        "missing tensor cls_token (embeddings.cls_token): needed to merge "
        "query/key/value");
  }
  const int64_t dim = cls->second.shape[2];
  for (const std::string& block : merge_blocks) {
    for (absl::string_view kind : {"weight", "bias"}) {
      const std::vector<int64_t> part_shape =
          kind == "weight" ? std::vector<int64_t>{dim, dim}
                           : std::vector<int64_t>{dim};
      io::Tensor merged;
      merged.shape = part_shape;
      merged.shape[0] = 3 * dim;
      merged.values.reserve(3 * dim * (kind == "weight" ? dim : 1));
      for (absl::string_view part : {"q", "k", "v"}) {
        const std::string dino = absl::StrCat(block, "attn.", part, ".", kind);
        TRANSEG_RETURN_IF_ERROR(CheckTensor(out, dino, part_shape));
        io::Tensor& t = out.tensors[dino];
        merged.values.insert(merged.values.end(), t.values.begin(),
                             t.values.end());
        out.tensors.erase(dino);
        out.file_name.erase(dino);
      }
      const std::string qkv = absl::StrCat(block, "attn.qkv.", kind);
      if (out.tensors.count(qkv) != 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            "tensor ", Describe(out, qkv), " and a query/key/value split of ",
            block, " are the same parameter"));
      }
      out.tensors.emplace(qkv, std::move(merged));
    }
  }
  return out;
}

// Moves the checked tensor `dino` out of `renamed` into a [rows, cols] matrix.
nn::RowMatrix TakeMatrix(Renamed* renamed, const std::string& dino,
                         int64_t rows, int64_t cols) {
  auto node = renamed->tensors.extract(dino);
  return Eigen::Map<const nn::RowMatrix>(node.mapped().values.data(), rows,
                                         cols);
}

nn::Vector TakeVector(Renamed* renamed, const std::string& dino) {
  auto node = renamed->tensors.extract(dino);
  const std::vector<float>& v = node.mapped().values;
  return Eigen::Map<const nn::Vector>(v.data(),
                                      static_cast<Eigen::Index>(v.size()));
}

}  // namespace

absl::StatusOr<io::TensorMap> ToDinoNames(io::TensorMap tensors) {
  TRANSEG_ASSIGN_OR_RETURN(Renamed renamed, Rename(std::move(tensors)));
  return std::move(renamed.tensors);
}

absl::StatusOr<VitWeights> VitWeightsFromTensors(io::TensorMap tensors) {
  TRANSEG_ASSIGN_OR_RETURN(Renamed renamed, Rename(std::move(tensors)));
  VitWeights w;
  TRANSEG_ASSIGN_OR_RETURN(w.config, InferVitConfig(renamed.tensors));
  const VitConfig& c = w.config;
  const int64_t d = c.embed_dim;
  const int64_t h = c.mlp_hidden;
  const int64_t p = c.patch_size;
  const int64_t grid_tokens = 1 + static_cast<int64_t>(c.pos_grid) * c.pos_grid;

  // Every expected tensor is checked before any is used.
  std::vector<std::pair<std::string, std::vector<int64_t>>> expected = {
      {"cls_token", {1, 1, d}},
      {"pos_embed", {1, grid_tokens, d}},
      {"patch_embed.proj.weight", {d, 3, p, p}},
      {"patch_embed.proj.bias", {d}},
      {"norm.weight", {d}},
      {"norm.bias", {d}}};
  if (c.num_register_tokens > 0) {
    expected.push_back({"register_tokens", {1, c.num_register_tokens, d}});
  }
  // DINOv2's mask token is checked, then dropped: it only replaces masked
  // patches in training (prepare_tokens_with_masks with masks=None).
  if (renamed.tensors.count("mask_token") != 0) {
    expected.push_back({"mask_token", {1, d}});
  }
  for (int b = 0; b < c.depth; ++b) {
    const std::string block = absl::StrCat("blocks.", b, ".");
    const std::vector<std::pair<std::string, std::vector<int64_t>>> layers = {
        {"norm1", {d}}, {"attn.qkv", {3 * d, d}}, {"attn.proj", {d, d}},
        {"norm2", {d}}, {"mlp.fc1", {h, d}},      {"mlp.fc2", {d, h}}};
    for (const auto& [layer, shape] : layers) {
      expected.push_back({absl::StrCat(block, layer, ".weight"), shape});
      expected.push_back({absl::StrCat(block, layer, ".bias"), {shape[0]}});
    }
    if (c.layer_scale) {
      expected.push_back({block + "ls1.gamma", {d}});
      expected.push_back({block + "ls2.gamma", {d}});
    }
  }
  for (const auto& [name, shape] : expected) {
    TRANSEG_RETURN_IF_ERROR(CheckTensor(renamed, name, shape));
  }
  if (renamed.tensors.size() != expected.size()) {
    for (const auto& [name, tensor] : renamed.tensors) {
      bool known = false;
      for (const auto& e : expected) known = known || e.first == name;
      if (!known) {
        return absl::InvalidArgumentError(absl::StrCat(
            "unknown tensor ", Describe(renamed, name), " for ", c.Name()));
      }
    }
  }

  w.cls_token = TakeVector(&renamed, "cls_token");
  w.pos_embed = TakeMatrix(&renamed, "pos_embed", grid_tokens, d);
  w.register_tokens =
      c.num_register_tokens > 0
          ? TakeMatrix(&renamed, "register_tokens", c.num_register_tokens, d)
          : nn::RowMatrix(0, d);
  w.patch_embed.weight =
      TakeMatrix(&renamed, "patch_embed.proj.weight", d, 3 * p * p);
  w.patch_embed.bias = TakeVector(&renamed, "patch_embed.proj.bias");
  w.norm.gamma = TakeVector(&renamed, "norm.weight");
  w.norm.beta = TakeVector(&renamed, "norm.bias");
  w.blocks.resize(c.depth);
  for (int b = 0; b < c.depth; ++b) {
    const std::string block = absl::StrCat("blocks.", b, ".");
    BlockWeights& bw = w.blocks[b];
    auto linear = [&](const std::string& layer, int64_t rows, int64_t cols,
                      nn::LinearWeights* out) {
      out->weight = TakeMatrix(&renamed, block + layer + ".weight", rows, cols);
      out->bias = TakeVector(&renamed, block + layer + ".bias");
    };
    auto norm = [&](const std::string& layer, nn::LayerNormWeights* out) {
      out->gamma = TakeVector(&renamed, block + layer + ".weight");
      out->beta = TakeVector(&renamed, block + layer + ".bias");
    };
    norm("norm1", &bw.norm1);
    linear("attn.qkv", 3 * d, d, &bw.qkv);
    linear("attn.proj", d, d, &bw.proj);
    norm("norm2", &bw.norm2);
    linear("mlp.fc1", h, d, &bw.fc1);
    linear("mlp.fc2", d, h, &bw.fc2);
    if (c.layer_scale) {
      bw.ls1 = TakeVector(&renamed, block + "ls1.gamma");
      bw.ls2 = TakeVector(&renamed, block + "ls2.gamma");
    }
  }
  return w;
}

absl::StatusOr<io::TensorMap> ReadWeightFile(const std::filesystem::path& path,
                                             const VitLoadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat("cannot open weight file ", path.string()));
  }
  char magic[4] = {0, 0, 0, 0};
  in.read(magic, 4);
  const bool zip = in.gcount() == 4 && magic[0] == 'P' && magic[1] == 'K' &&
                   magic[2] == 3 && magic[3] == 4;
  // A bare pickle (PROTO opcode 0x80) is torch's legacy pre-1.6 format: the
  // torch reader names it (UNIMPLEMENTED, "re-save") where the safetensors
  // reader could only report a nonsensical header length.
  const bool legacy_pickle =
      in.gcount() >= 1 && static_cast<unsigned char>(magic[0]) == 0x80;
  in.close();
  if (zip || legacy_pickle) {
    io::TorchReadOptions torch;
    torch.key = options.checkpoint_key;
    return io::ReadTorchCheckpoint(path, torch);
  }
  return io::ReadSafetensors(path);
}

}  // namespace transeg::vit
