// File: tests/core/vit/dinov2_model_test.cc
//
// DINOv2 exactness against PyTorch: tests/testdata/vit/make_dinov2_fixtures.py
// runs a re-implementation of the official DinoVisionTransformer (hub
// settings: offset 0.1 without registers, offset 0 and antialias with them)
// on the deterministic weights of deterministic_weights.h. Full-width
// ViT-S/14 and ViT-B/14 (12 blocks, 37x37 position grid) come from memory;
// a 2-block D=64 model comes from files in the official hub layout (.pth) and
// in Hugging Face names (safetensors), with and without registers.
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "core/io/safetensors.h"
#include "core/vit/vit_model.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/vit/deterministic_weights.h"
#include "tests/core/vit/golden.h"
#include "tests/testing/sample_data.h"

namespace transeg::vit {
namespace {

using testing::ExpectMatchesGolden;
using testing::ExpectNearGolden;
using ::testing::HasSubstr;
using testing::kFixtures;

struct Arch {
  const char* name;
  int dim, depth, patch, grid, registers;
  uint32_t seed;
};
constexpr Arch kS14{"dinov2_s14", 384, 12, 14, 37, 0, 21};
constexpr Arch kS14Reg{"dinov2_s14_reg", 384, 12, 14, 37, 4, 22};
constexpr Arch kB14{"dinov2_b14", 768, 12, 14, 37, 0, 23};
constexpr Arch kB14Reg{"dinov2_b14_reg", 768, 12, 14, 37, 4, 24};
constexpr Arch kMini2{"mini2", 64, 2, 14, 4, 0, 31};
constexpr Arch kMini2Reg{"mini2_reg", 64, 2, 14, 4, 4, 32};

// make_dinov2_fixtures.py IMAGE_SEED.
uint32_t ImageSeed(int h, int w) {
  if (h == 224 && w == 224) return 101;
  if (h == 130 && w == 170) return 105;
  return 106;  // 70x98
}

io::TensorMap Weights(const Arch& a) {
  return testing::DeterministicDinov2Weights(a.seed, a.dim, a.depth, a.patch,
                                             a.grid, a.registers);
}

std::unique_ptr<VitModel> Build(const Arch& a) {
  auto model = VitModel::FromTensors(Weights(a));
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? *std::move(model) : nullptr;
}

cv::Mat Image(int h, int w) {
  return testing::DeterministicImageBgr(ImageSeed(h, w), h, w);
}

class Dinov2ArchTest
    : public ::testing::TestWithParam<std::tuple<Arch, std::pair<int, int>>> {};

TEST_P(Dinov2ArchTest, MatchesOfficialPyTorch) {
  const auto& [arch, size] = GetParam();
  const auto model = Build(arch);
  ASSERT_NE(model, nullptr);
  const VitConfig& c = model->config();
  EXPECT_TRUE(c.layer_scale);
  EXPECT_EQ(c.num_register_tokens, arch.registers);
  EXPECT_EQ(c.pos_grid, 37);
  EXPECT_EQ(c.num_heads, arch.dim / 64);
  EXPECT_EQ(c.Name(), absl::StrCat("dinov2_vit", arch.dim == 384 ? "s" : "b",
                                   "14", arch.registers ? "_reg" : ""));
  ForwardOptions options;
  options.num_threads = 2;
  auto out = model->Forward(Image(size.first, size.second), options);
  ASSERT_TRUE(out.ok()) << out.status();
  // 130x170 is cropped to 126x168.
  EXPECT_EQ(out->grid_h, size.first / 14);
  EXPECT_EQ(out->grid_w, size.second / 14);
  EXPECT_EQ(out->register_tokens.rows(), arch.registers);
  ExpectMatchesGolden(
      *out, absl::StrCat(arch.name, "_", size.first, "x", size.second));
}

INSTANTIATE_TEST_SUITE_P(
    ViTS14AndViTB14, Dinov2ArchTest,
    ::testing::Combine(::testing::Values(kS14, kS14Reg, kB14, kB14Reg),
                       ::testing::Values(std::make_pair(224, 224),
                                         std::make_pair(130, 170))),
    [](const auto& info) {
      return absl::StrCat(std::get<0>(info.param).name, "_",
                          std::get<1>(info.param).first, "x",
                          std::get<1>(info.param).second);
    });

// The small model from the files torch wrote: official hub names (.pth) and
// Hugging Face names (safetensors) give the official model's outputs, with
// the interpolation rule set by the registers whatever the naming.
class Dinov2FileTest : public ::testing::TestWithParam<
                           std::tuple<const char*, std::pair<int, int>>> {};

TEST_P(Dinov2FileTest, LoadsAndMatchesOfficialPyTorch) {
  const auto& [file, size] = GetParam();
  const std::string name = file;
  const Arch& arch =
      name.find("_reg") != std::string::npos ? kMini2Reg : kMini2;
  auto model = VitModel::Load(kFixtures / name, VitLoadOptions());
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->config().Name(),
            absl::StrCat("dinov2(dim=64,depth=2,heads=1,registers=",
                         arch.registers, ")/14"));
  EXPECT_EQ((*model)->config().interpolate_antialias, arch.registers > 0);
  auto out = (*model)->Forward(Image(size.first, size.second), {});
  ASSERT_TRUE(out.ok()) << out.status();
  const std::string prefix =
      absl::StrCat(arch.name, "_", size.first, "x", size.second);
  ExpectMatchesGolden(*out, prefix);
  // Bit for bit the in-memory deterministic model.
  auto reference = Build(arch)->Forward(Image(size.first, size.second), {});
  ASSERT_TRUE(reference.ok());
  EXPECT_EQ(reference->patch_tokens, out->patch_tokens);
}

INSTANTIATE_TEST_SUITE_P(
    HubAndHuggingFace, Dinov2FileTest,
    ::testing::Combine(
        ::testing::Values("mini2_hub.pth", "mini2_hf.safetensors",
                          "mini2_reg_hub.pth", "mini2_reg_hf.safetensors"),
        ::testing::Values(std::make_pair(224, 224), std::make_pair(70, 98))),
    [](const auto& info) {
      std::string file = std::get<0>(info.param);
      for (char& ch : file) {
        if (ch == '.') ch = '_';
      }
      return absl::StrCat(file, "_", std::get<1>(info.param).first, "x",
                          std::get<1>(info.param).second);
    });

TEST(Dinov2ModelTest, ClassificationWrapperPrefixesAreStripped) {
  // Dinov2(WithRegisters)ForImageClassification: "dinov2." /
  // "dinov2_with_registers." before the backbone, a "classifier." head.
  for (const auto& [file, prefix] :
       {std::pair<const char*, const char*>{"mini2_hf.safetensors", "dinov2."},
        {"mini2_reg_hf.safetensors", "dinov2_with_registers."}}) {
    auto tensors = io::ReadSafetensors(kFixtures / file);
    ASSERT_TRUE(tensors.ok()) << tensors.status();
    io::TensorMap wrapped;
    for (auto& [name, t] : *tensors) wrapped[prefix + name] = std::move(t);
    wrapped["classifier.weight"] =
        wrapped[std::string(prefix) + "layernorm.weight"];
    auto model = VitModel::FromTensors(std::move(wrapped));
    ASSERT_TRUE(model.ok()) << file << ": " << model.status();
    auto direct = VitModel::Load(kFixtures / file, {});
    ASSERT_TRUE(direct.ok());
    auto a = (*model)->Forward(Image(70, 98), {});
    auto b = (*direct)->Forward(Image(70, 98), {});
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->patch_tokens, b->patch_tokens) << file;
  }
}

TEST(Dinov2ModelTest, AttentionCoversClsRegistersAndPatches) {
  for (const Arch* arch : {&kMini2, &kMini2Reg}) {
    const auto model = Build(*arch);
    ASSERT_NE(model, nullptr);
    ForwardOptions options;
    options.attention = true;
    options.num_intermediate_layers = 1;
    auto out = model->Forward(Image(70, 98), options);
    ASSERT_TRUE(out.ok()) << out.status();
    const int tokens = 1 + arch->registers + 35;
    ASSERT_TRUE(out->attention.has_value());
    EXPECT_EQ(out->attention->num_tokens, tokens);
    ExpectNearGolden(out->attention->values.data(),
                     out->attention->values.size(),
                     absl::StrCat(arch->name, "_70x98_attention.npy"));
    // The last intermediate layer is [CLS; registers; patches].
    const nn::RowMatrix& last = out->intermediate_layers[0];
    ASSERT_EQ(last.rows(), tokens);
    EXPECT_EQ(last.row(0), out->cls_token.transpose());
    EXPECT_EQ(last.middleRows(1, arch->registers), out->register_tokens);
    EXPECT_EQ(last.bottomRows(35), out->patch_tokens);
  }
}

TEST(Dinov2ModelTest, InterpolationRuleMatters) {
  // The registers' rule (size-based, antialiased) on a model without them
  // gives other tokens: the golden can tell the two rules apart.
  io::TensorMap w = Weights(kMini2);
  auto model = VitModel::FromTensors(std::move(w));
  ASSERT_TRUE(model.ok());
  auto official = (*model)->Forward(Image(70, 98), {});
  ASSERT_TRUE(official.ok());
  io::TensorMap with_registers = Weights(kMini2);
  io::Tensor zero;
  zero.shape = {1, 1, 64};
  zero.values.assign(64, 0.0f);
  with_registers["register_tokens"] = zero;
  auto other = VitModel::FromTensors(std::move(with_registers));
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_EQ((*other)->config().interpolate_offset, 0.0);
  auto changed = (*other)->Forward(Image(70, 98), {});
  ASSERT_TRUE(changed.ok());
  EXPECT_GT(
      (changed->patch_tokens - official->patch_tokens).cwiseAbs().maxCoeff(),
      1e-2);
}

TEST(Dinov2ModelTest, BadWeightsAreErrorsNamingTheTensor) {
  struct Case {
    const Arch* arch;
    std::function<void(io::TensorMap*)> edit;
    absl::StatusCode code;
    const char* message;
  };
  const std::vector<Case> cases = {
      {&kMini2Reg,
       [](io::TensorMap* w) {
         (*w)["blocks.1.ls2.gamma"].shape = {32, 2};
       },
       absl::StatusCode::kInvalidArgument,
       "blocks.1.ls2.gamma has shape [32,2], expected [64]"},
      {&kMini2Reg, [](io::TensorMap* w) { w->erase("blocks.0.ls2.gamma"); },
       absl::StatusCode::kInvalidArgument, "missing tensor blocks.0.ls2.gamma"},
      {&kMini2Reg,
       [](io::TensorMap* w) {
         (*w)["register_tokens"].shape = {1, 64, 4};
       },
       absl::StatusCode::kInvalidArgument,
       "register_tokens has shape [1,64,4]"},
      {&kMini2,
       [](io::TensorMap* w) {
         (*w)["mask_token"].shape = {1, 1, 64};
       },
       absl::StatusCode::kInvalidArgument,
       "mask_token has shape [1,1,64], expected [1,64]"},
      {&kMini2,
       [](io::TensorMap* w) {
         (*w)["blocks.0.ls3.gamma"] = (*w)["blocks.0.ls1.gamma"];
       },
       absl::StatusCode::kInvalidArgument, "unknown tensor blocks.0.ls3.gamma"},
      // Hugging Face LayerScale names are only those of encoder.layer.N.
      {&kMini2,
       [](io::TensorMap* w) {
         (*w)["blocks.0.layer_scale1.lambda1"] =
             w->extract("blocks.0.ls1.gamma").mapped();
       },
       absl::StatusCode::kInvalidArgument,
       "unknown tensor blocks.0.layer_scale1.lambda1"},
      // ViT-g's SwiGLU feed-forward, in either naming.
      {&kMini2,
       [](io::TensorMap* w) {
         (*w)["blocks.0.mlp.w12.weight"] = (*w)["blocks.0.mlp.fc1.weight"];
       },
       absl::StatusCode::kUnimplemented,
       "tensor blocks.0.mlp.w12.weight belongs to a SwiGLU feed-forward"},
      {&kMini2,
       [](io::TensorMap* w) {
         (*w)["encoder.layer.0.mlp.weights_in.weight"] =
             (*w)["blocks.0.mlp.fc1.weight"];
       },
       absl::StatusCode::kUnimplemented,
       "tensor encoder.layer.0.mlp.weights_in.weight belongs to a SwiGLU"},
  };
  for (const Case& c : cases) {
    io::TensorMap w = Weights(*c.arch);
    c.edit(&w);
    const absl::Status s = VitModel::FromTensors(std::move(w)).status();
    EXPECT_EQ(s.code(), c.code) << c.message << ": " << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.message));
  }
}

std::string Truncate(const std::string& file, const std::filesystem::path& to) {
  std::ifstream in(kFixtures / file, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)),
                          std::istreambuf_iterator<char>());
  EXPECT_GT(bytes.size(), 100000u) << file;
  std::ofstream(to, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  return VitModel::Load(to, {}).status().ToString();
}

TEST(Dinov2ModelTest, TruncatedFilesAreDataLoss) {
  transeg::testing::ScopedTempDir dir;
  // safetensors: the header survives, so the reader names the first tensor
  // whose bytes are missing.
  EXPECT_THAT(Truncate("mini2_reg_hf.safetensors", dir.path() / "a"),
              ::testing::ContainsRegex("DATA_LOSS.*tensor \"encoder\\.layer"));
  // torch zip: the central directory is at the end, so only the file can be
  // named.
  EXPECT_THAT(Truncate("mini2_reg_hub.pth", dir.path() / "b"),
              ::testing::ContainsRegex("DATA_LOSS: .*/b: .*truncated"));
}

}  // namespace
}  // namespace transeg::vit
