// File: tests/core/vit/vit_weights_test.cc
//
// The loader's name mapping and its checks on bad weights: every defect is an
// error naming the tensor (with both shapes where shapes disagree), never a
// crash, and truncated or corrupted files fail in the readers.
#include "core/vit/vit_weights.h"

#include <fstream>
#include <string>

#include "core/io/safetensors.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/vit/deterministic_weights.h"
#include "tests/testing/sample_data.h"

namespace transeg::vit {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

io::TensorMap Mini() { return testing::DeterministicWeights(1, 64, 2, 8, 8); }

// Renames DINO names with a prefix (as full checkpoints and HF wrappers do).
io::TensorMap WithPrefix(io::TensorMap in, const std::string& prefix) {
  io::TensorMap out;
  for (auto& [name, t] : in) out[prefix + name] = std::move(t);
  return out;
}

// The Hugging Face layout of block 0's attention, split from qkv.
io::TensorMap SplitQkvOfBlock0(io::TensorMap w) {
  for (const char* kind : {"weight", "bias"}) {
    io::Tensor qkv =
        w.extract(std::string("blocks.0.attn.qkv.") + kind).mapped();
    const size_t part = qkv.values.size() / 3;
    const char* names[] = {"query", "key", "value"};
    for (int i = 0; i < 3; ++i) {
      io::Tensor t;
      t.shape = qkv.shape;
      t.shape[0] /= 3;
      t.values.assign(qkv.values.begin() + i * part,
                      qkv.values.begin() + (i + 1) * part);
      w[std::string("encoder.layer.0.attention.attention.") + names[i] + "." +
        kind] = t;
    }
  }
  return w;
}

TEST(VitWeightsTest, DinoNamesLoad) {
  auto w = VitWeightsFromTensors(Mini());
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(w->config.embed_dim, 64);
  EXPECT_EQ(w->config.num_heads, 1);
  EXPECT_EQ(w->config.depth, 2);
  EXPECT_EQ(w->config.patch_size, 8);
  EXPECT_EQ(w->config.mlp_hidden, 256);
  EXPECT_EQ(w->blocks.size(), 2u);
  EXPECT_EQ(w->patch_embed.weight.rows(), 64);
  EXPECT_EQ(w->patch_embed.weight.cols(), 192);
  EXPECT_EQ(w->pos_embed.rows(), 65);
  // The conv weight [D,3,p,p] flattens to (c, ky, kx) columns.
  const io::TensorMap raw = Mini();
  const io::Tensor& conv = raw.at("patch_embed.proj.weight");
  EXPECT_EQ(w->patch_embed.weight(5, 2 * 64 + 3 * 8 + 7),
            conv.values[5 * 192 + 2 * 64 + 3 * 8 + 7]);
}

TEST(VitWeightsTest, PrefixesAndHeadsAreHandled) {
  for (const char* prefix :
       {"module.", "backbone.", "module.backbone.", "vit."}) {
    io::TensorMap w = WithPrefix(Mini(), prefix);
    w[std::string(prefix) + "head.mlp.0.weight"] =
        io::Tensor{io::DType::kF32, {2}, {1, 2}};
    w["pooler.dense.weight"] = io::Tensor{io::DType::kF32, {1}, {1}};
    auto loaded = VitWeightsFromTensors(std::move(w));
    EXPECT_TRUE(loaded.ok()) << prefix << ": " << loaded.status();
  }
}

TEST(VitWeightsTest, HuggingFaceSplitIsMergedInQkvOrder) {
  auto merged = VitWeightsFromTensors(SplitQkvOfBlock0(Mini()));
  auto direct = VitWeightsFromTensors(Mini());
  ASSERT_TRUE(merged.ok()) << merged.status();
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(merged->blocks[0].qkv.weight, direct->blocks[0].qkv.weight);
  EXPECT_EQ(merged->blocks[0].qkv.bias, direct->blocks[0].qkv.bias);
}

TEST(VitWeightsTest, MisShapedTensorNamesBothShapes) {
  io::TensorMap w = Mini();
  w["blocks.1.mlp.fc2.weight"].shape = {256, 64};  // transposed
  auto loaded = VitWeightsFromTensors(std::move(w));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              AllOf(HasSubstr("blocks.1.mlp.fc2.weight"), HasSubstr("[256,64]"),
                    HasSubstr("[64,256]")));
}

TEST(VitWeightsTest, MisShapedHuggingFacePartNamesTheFileName) {
  io::TensorMap w = SplitQkvOfBlock0(Mini());
  auto& key = w["encoder.layer.0.attention.attention.key.weight"];
  key.shape = {32, 128};
  auto loaded = VitWeightsFromTensors(std::move(w));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              AllOf(HasSubstr("encoder.layer.0.attention.attention.key.weight"),
                    HasSubstr("[32,128]"), HasSubstr("[64,64]")));
}

TEST(VitWeightsTest, MissingTensorsAreNamed) {
  for (const char* name :
       {"blocks.1.norm2.bias", "norm.weight", "pos_embed", "cls_token",
        "patch_embed.proj.weight", "blocks.0.mlp.fc1.weight"}) {
    io::TensorMap w = Mini();
    w.erase(name);
    auto loaded = VitWeightsFromTensors(std::move(w));
    EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument)
        << name;
    EXPECT_THAT(loaded.status().message(), HasSubstr(name));
  }
  io::TensorMap split = SplitQkvOfBlock0(Mini());
  split.erase("encoder.layer.0.attention.attention.value.bias");
  auto loaded = VitWeightsFromTensors(std::move(split));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(), HasSubstr("attn.v.bias"));
}

TEST(VitWeightsTest, BlockGapIsMissingTensor) {
  io::TensorMap w = Mini();
  for (auto it = w.begin(); it != w.end();) {
    it = it->first.rfind("blocks.1.", 0) == 0 ? w.erase(it) : std::next(it);
  }
  // Block 4 without blocks 1..3: depth 5 inferred, blocks.1.* missing.
  for (const auto& [name, t] : Mini()) {
    if (name.rfind("blocks.0.", 0) == 0) w["blocks.4." + name.substr(9)] = t;
  }
  auto loaded = VitWeightsFromTensors(std::move(w));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(), HasSubstr("missing tensor blocks.1."));
}

TEST(VitWeightsTest, UnknownTensorsAreRejected) {
  for (const char* name :
       {"blocks.0.attn.qkv.scale", "fc_norm.weight", "blocks.x.norm1.weight",
        "encoder.layer.0.attention.weird.weight", "mask_token"}) {
    io::TensorMap w = Mini();
    w[name] = io::Tensor{io::DType::kF32, {64}, std::vector<float>(64)};
    auto loaded = VitWeightsFromTensors(std::move(w));
    EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument)
        << name;
    EXPECT_THAT(loaded.status().message(), HasSubstr(name));
  }
}

TEST(VitWeightsTest, DuplicateParameterIsRejected) {
  io::TensorMap w = Mini();
  w["embeddings.cls_token"] = w.at("cls_token");
  auto loaded = VitWeightsFromTensors(std::move(w));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(), HasSubstr("cls_token"));
}

TEST(VitWeightsTest, WrongDtypeAndValueCount) {
  io::TensorMap w = Mini();
  w["blocks.0.norm1.weight"].stored_dtype = io::DType::kI64;
  auto loaded = VitWeightsFromTensors(std::move(w));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              AllOf(HasSubstr("blocks.0.norm1.weight"), HasSubstr("int64")));

  io::TensorMap short_values = Mini();
  short_values["blocks.0.attn.proj.weight"].values.resize(10);
  loaded = VitWeightsFromTensors(std::move(short_values));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(loaded.status().message(),
              HasSubstr("blocks.0.attn.proj.weight"));
}

TEST(VitWeightsTest, ImpossibleArchitectures) {
  io::TensorMap w = Mini();
  w["cls_token"].shape = {1, 1, 60};
  EXPECT_EQ(VitWeightsFromTensors(std::move(w)).status().code(),
            absl::StatusCode::kInvalidArgument);
  io::TensorMap pos = Mini();
  pos["pos_embed"].shape = {1, 64, 64};  // 63 patches: not a square grid
  EXPECT_THAT(VitWeightsFromTensors(std::move(pos)).status().message(),
              HasSubstr("pos_embed"));
  EXPECT_EQ(VitWeightsFromTensors({}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteAll(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary) << bytes;
}

TEST(VitWeightsTest, TruncatedAndCorruptedFilesFailCleanly) {
  transeg::testing::ScopedTempDir dir;
  for (const char* file : {"mini_dino.safetensors", "mini_hf.safetensors",
                           "mini_state_dict.pth", "mini_full_checkpoint.pth"}) {
    const std::string bytes =
        ReadAll(std::filesystem::path("tests/testdata/vit") / file);
    ASSERT_GT(bytes.size(), 1000u) << file;
    const std::filesystem::path path = dir.path() / file;
    // Truncations at many lengths, dense near the header.
    for (size_t len :
         {size_t{0}, size_t{1}, size_t{4}, size_t{7}, size_t{8}, size_t{9},
          size_t{30}, size_t{100}, size_t{500}, bytes.size() / 3,
          bytes.size() / 2, bytes.size() - 100, bytes.size() - 1}) {
      WriteAll(path, bytes.substr(0, len));
      auto tensors = ReadWeightFile(path, VitLoadOptions());
      EXPECT_FALSE(tensors.ok() &&
                   VitWeightsFromTensors(*std::move(tensors)).ok())
          << file << " truncated to " << len;
    }
    // Flipped bytes in the first kilobyte: an error or, where the flip hits
    // padding, a successful load; never a crash.
    for (size_t at = 0; at < 1024; at += 37) {
      std::string flipped = bytes;
      flipped[at] = static_cast<char>(flipped[at] ^ 0x5A);
      WriteAll(path, flipped);
      auto tensors = ReadWeightFile(path, VitLoadOptions());
      if (tensors.ok()) (void)VitWeightsFromTensors(*std::move(tensors));
    }
  }
  EXPECT_EQ(
      ReadWeightFile(dir.path() / "absent.safetensors", {}).status().code(),
      absl::StatusCode::kNotFound);
}

TEST(VitWeightsTest, LegacyTorchFileGetsTheTorchReadersAnswer) {
  // torch.save's pre-1.6 format is a bare pickle: it must reach the torch
  // reader (UNIMPLEMENTED naming the legacy format), not the safetensors one.
  absl::StatusOr<io::TensorMap> tensors =
      ReadWeightFile("tests/testdata/io/legacy.pth", VitLoadOptions());
  EXPECT_EQ(tensors.status().code(), absl::StatusCode::kUnimplemented)
      << tensors.status();
  EXPECT_THAT(tensors.status().message(), ::testing::HasSubstr("legacy"));
}

TEST(VitWeightsTest, IntegerTensorInFileIsRejected) {
  transeg::testing::ScopedTempDir dir;
  const std::filesystem::path path = dir.path() / "w.safetensors";
  ASSERT_TRUE(io::WriteSafetensors(path, Mini()).ok());
  // Relabel norm.bias as int32 in the JSON header (same element size, so the
  // offsets stay valid): the reader accepts it, the loader must not.
  std::string bytes = ReadAll(path);
  const size_t entry = bytes.find("\"norm.bias\"");
  ASSERT_NE(entry, std::string::npos);
  const size_t dtype = bytes.find("F32", entry);
  ASSERT_NE(dtype, std::string::npos);
  bytes.replace(dtype, 3, "I32");
  WriteAll(path, bytes);
  auto tensors = ReadWeightFile(path, {});
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  auto loaded = VitWeightsFromTensors(*std::move(tensors));
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              AllOf(HasSubstr("norm.bias"), HasSubstr("int32")));
}

}  // namespace
}  // namespace transeg::vit
