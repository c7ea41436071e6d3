// File: tests/core/vit/vit_model_test.cc
//
// Exactness against PyTorch: tests/testdata/vit/make_fixtures.py runs DINO's
// vision transformer (written from dino.md) on the deterministic weights and
// images of deterministic_weights.h and stores the outputs. The tolerance is
// the 1e-4 max abs difference (golden.h); float32-vs-float64 noise in
// torch is ~5e-6 (printed by the script).
#include "core/vit/vit_model.h"

#include <string>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "core/io/npy.h"
#include "core/io/safetensors.h"
#include "gtest/gtest.h"
#include "tests/core/vit/deterministic_weights.h"
#include "tests/core/vit/golden.h"
#include "tests/testing/sample_data.h"

namespace transeg::vit {
namespace {

using testing::ExpectMatchesGolden;
using testing::Golden;
using testing::kFixtures;
using testing::kTolerance;
using testing::MaxDiff;

struct Arch {
  const char* name;
  int dim, depth, patch, grid;
  uint32_t seed;
};
constexpr Arch kTiny8{"vit_tiny8", 192, 12, 8, 28, 11};
constexpr Arch kSmall8{"vit_small8", 384, 12, 8, 28, 12};
constexpr Arch kSmall16{"vit_small16", 384, 12, 16, 14, 13};
constexpr Arch kMini{"mini", 64, 2, 8, 8, 1};

uint32_t ImageSeed(int h, int w) {
  if (h == 224 && w == 224) return 101;
  if (h == 160 && w == 224) return 102;
  if (h == 230 && w == 235) return 103;
  return 104;  // 64x80, the mini model's input
}

std::unique_ptr<VitModel> BuildModel(const Arch& a, uint32_t seed) {
  auto model = VitModel::FromTensors(
      testing::DeterministicWeights(seed, a.dim, a.depth, a.patch, a.grid));
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? *std::move(model) : nullptr;
}

class OfficialArchTest
    : public ::testing::TestWithParam<std::tuple<Arch, std::pair<int, int>>> {};

TEST_P(OfficialArchTest, MatchesPyTorch) {
  const auto& [arch, size] = GetParam();
  const auto model = BuildModel(arch, arch.seed);
  ASSERT_NE(model, nullptr);
  EXPECT_EQ(model->config().depth, 12);
  const cv::Mat image = testing::DeterministicImageBgr(
      ImageSeed(size.first, size.second), size.first, size.second);
  ForwardOptions options;
  options.num_threads = 2;
  auto out = model->Forward(image, options);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->grid_h, size.first / arch.patch);
  EXPECT_EQ(out->grid_w, size.second / arch.patch);
  ExpectMatchesGolden(
      *out, absl::StrCat(arch.name, "_", size.first, "x", size.second));
}

INSTANTIATE_TEST_SUITE_P(
    AllSizes, OfficialArchTest,
    ::testing::Combine(::testing::Values(kTiny8, kSmall8, kSmall16),
                       ::testing::Values(std::make_pair(224, 224),
                                         std::make_pair(160, 224),
                                         std::make_pair(230, 235))),
    [](const auto& info) {
      return absl::StrCat(std::get<0>(info.param).name, "_",
                          std::get<1>(info.param).first, "x",
                          std::get<1>(info.param).second);
    });

TEST(VitModelTest, AttentionAndIntermediateLayersMatchPyTorch) {
  const auto model = BuildModel(kSmall16, kSmall16.seed);
  ASSERT_NE(model, nullptr);
  ForwardOptions options;
  options.attention = true;
  options.num_intermediate_layers = 3;
  auto out =
      model->Forward(testing::DeterministicImageBgr(102, 160, 224), options);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_TRUE(out->attention.has_value());
  EXPECT_EQ(out->attention->num_heads, 6);
  EXPECT_EQ(out->attention->num_tokens, 141);
  const io::Tensor attn = Golden("vit_small16_160x224_attention.npy");
  EXPECT_EQ(attn.shape, (std::vector<int64_t>{6, 141, 141}));
  const double d = MaxDiff(out->attention->values.data(),
                           out->attention->values.size(), attn);
  EXPECT_GE(d, 0);
  EXPECT_LE(d, kTolerance);

  const io::Tensor last3 = Golden("vit_small16_160x224_last3.npy");
  ASSERT_EQ(out->intermediate_layers.size(), 3u);
  ASSERT_EQ(last3.shape, (std::vector<int64_t>{3, 141, 384}));
  for (int i = 0; i < 3; ++i) {
    const nn::RowMatrix& layer = out->intermediate_layers[i];
    ASSERT_EQ(layer.rows(), 141);
    double m = 0;
    for (Eigen::Index k = 0; k < layer.size(); ++k) {
      m = std::max(m, std::abs(double{layer.data()[k]} -
                               last3.values[i * layer.size() + k]));
    }
    EXPECT_LE(m, kTolerance) << "intermediate layer " << i;
  }
  // The last intermediate layer is the normal output.
  EXPECT_EQ(out->intermediate_layers[2].row(0), out->cls_token.transpose());
  EXPECT_EQ(out->intermediate_layers[2].bottomRows(140), out->patch_tokens);
  ExpectMatchesGolden(*out, "vit_small16_160x224");
}

TEST(VitModelTest, TiledAttentionOutputEqualsRequestedAttentionPath) {
  // With and without materialising attention the outputs agree to rounding.
  const auto model = BuildModel(kTiny8, kTiny8.seed);
  ASSERT_NE(model, nullptr);
  const cv::Mat image = testing::DeterministicImageBgr(101, 224, 224);
  ForwardOptions plain, with_attention;
  with_attention.attention = true;
  auto a = model->Forward(image, plain);
  auto b = model->Forward(image, with_attention);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT((a->patch_tokens - b->patch_tokens).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_FALSE(a->attention.has_value());
}

TEST(VitModelTest, ThreadCountsAndBatchAgree) {
  const auto model = BuildModel(kMini, kMini.seed);
  ASSERT_NE(model, nullptr);
  std::vector<cv::Mat> frames = {testing::DeterministicImageBgr(104, 64, 80),
                                 testing::DeterministicImageBgr(101, 224, 224),
                                 testing::DeterministicImageBgr(102, 160, 224)};
  ForwardOptions one, two;
  two.num_threads = 2;
  auto batch = model->ForwardBatch(frames, two);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_EQ(batch->size(), 3u);
  for (size_t i = 0; i < frames.size(); ++i) {
    auto a = model->Forward(frames[i], one);
    auto b = model->Forward(frames[i], two);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_LT((a->patch_tokens - b->patch_tokens).cwiseAbs().maxCoeff(), 1e-5);
    EXPECT_EQ((*batch)[i].patch_tokens, a->patch_tokens);
  }
  frames.push_back(cv::Mat(4, 4, CV_8UC3));
  auto bad = model->ForwardBatch(frames, two);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
}

// Every weight format, written by torch, read by core/io and the one loader.
class WeightFormatTest : public ::testing::TestWithParam<const char*> {};

TEST_P(WeightFormatTest, LoadsAndMatchesPyTorch) {
  auto model = VitModel::Load(kFixtures / GetParam(), VitLoadOptions());
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->config().embed_dim, 64);
  EXPECT_EQ((*model)->config().depth, 2);
  EXPECT_EQ((*model)->config().pos_grid, 8);
  ForwardOptions options;
  options.attention = true;
  options.num_intermediate_layers = 2;
  auto out =
      (*model)->Forward(testing::DeterministicImageBgr(104, 64, 80), options);
  ASSERT_TRUE(out.ok()) << out.status();
  ExpectMatchesGolden(*out, "mini_64x80");
  ASSERT_TRUE(out->attention.has_value());
  EXPECT_LE(
      MaxDiff(out->attention->values.data(), out->attention->values.size(),
              Golden("mini_64x80_attention.npy")),
      kTolerance);
  const io::Tensor last2 = Golden("mini_64x80_last2.npy");
  ASSERT_EQ(last2.values.size(), 2u * 81 * 64);
  for (int i = 0; i < 2; ++i) {
    double m = 0;
    for (int k = 0; k < 81 * 64; ++k) {
      m = std::max(m, std::abs(double{out->intermediate_layers[i].data()[k]} -
                               last2.values[i * 81 * 64 + k]));
    }
    EXPECT_LE(m, kTolerance);
  }
  // Same weights as the in-memory deterministic model, bit for bit.
  const auto reference = BuildModel(kMini, kMini.seed);
  auto ref_out =
      reference->Forward(testing::DeterministicImageBgr(104, 64, 80), options);
  ASSERT_TRUE(ref_out.ok());
  EXPECT_EQ(ref_out->patch_tokens, out->patch_tokens);
}

INSTANTIATE_TEST_SUITE_P(AllFormats, WeightFormatTest,
                         ::testing::Values("mini_dino.safetensors",
                                           "mini_hf.safetensors",
                                           "mini_state_dict.pth",
                                           "mini_full_checkpoint.pth"));

TEST(VitModelTest, FullCheckpointStudentIsSelectable) {
  VitLoadOptions student;
  student.checkpoint_key = "student";
  auto model = VitModel::Load(kFixtures / "mini_full_checkpoint.pth", student);
  ASSERT_TRUE(model.ok()) << model.status();
  const cv::Mat image = testing::DeterministicImageBgr(104, 64, 80);
  auto out = (*model)->Forward(image, {});
  ASSERT_TRUE(out.ok());
  // The student has its own weights (seed 2), not the teacher's.
  auto expected = BuildModel(kMini, 2)->Forward(image, {});
  ASSERT_TRUE(expected.ok());
  EXPECT_EQ(out->patch_tokens, expected->patch_tokens);
  EXPECT_GT(MaxDiff(out->patch_tokens.data(), out->patch_tokens.size(),
                    Golden("mini_64x80_patch_tokens.npy")),
            0.1);
}

TEST(VitModelTest, OnePatchImageAndLoadErrorsNameTheFile) {
  const auto model = BuildModel(kMini, kMini.seed);
  ASSERT_NE(model, nullptr);
  // 9x15 crops to one 8x8 patch: the 8x8 position grid is resampled to 1x1.
  auto out = model->Forward(testing::DeterministicImageBgr(5, 9, 15), {});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->grid_h, 1);
  EXPECT_EQ(out->grid_w, 1);
  EXPECT_EQ(out->patch_tokens.rows(), 1);
  EXPECT_TRUE(out->patch_tokens.allFinite());

  transeg::testing::ScopedTempDir dir;
  io::TensorMap w = testing::DeterministicWeights(1, 64, 2, 8, 8);
  w.erase("blocks.1.mlp.fc2.bias");
  const std::filesystem::path path = dir.path() / "broken.safetensors";
  ASSERT_TRUE(io::WriteSafetensors(path, w).ok());
  auto loaded = VitModel::Load(path, {});
  EXPECT_EQ(loaded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(loaded.status().message()).find("broken.safetensors"),
            std::string::npos);
  EXPECT_NE(
      std::string(loaded.status().message()).find("blocks.1.mlp.fc2.bias"),
      std::string::npos);
}

TEST(VitModelTest, ForwardRejectsBadInput) {
  const auto model = BuildModel(kMini, kMini.seed);
  ASSERT_NE(model, nullptr);
  ForwardOptions options;
  EXPECT_EQ(model->Forward(cv::Mat(7, 100, CV_8UC3), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(model->Forward(cv::Mat(), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(model->Forward(cv::Mat(64, 64, CV_8UC1), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(model->Forward(cv::Mat(64, 64, CV_8UC4), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.num_intermediate_layers = 3;  // depth is 2
  EXPECT_EQ(
      model->Forward(cv::Mat(64, 64, CV_8UC3, cv::Scalar(1, 2, 3)), options)
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
  ImageTensor ragged{12, 16, std::vector<float>(3 * 12 * 16)};
  EXPECT_EQ(model->ForwardTensor(ragged, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::vit
