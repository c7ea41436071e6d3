// File: tests/core/vit/vit_config_test.cc
#include "core/vit/vit_config.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/vit/preprocess.h"
#include "gtest/gtest.h"
#include "tests/core/vit/deterministic_weights.h"

namespace transeg::vit {
namespace {

TEST(VitConfigTest, InfersOfficialArchitectures) {
  struct Case {
    int dim, patch, grid;
    const char* name;
  };
  for (const Case& c :
       {Case{192, 8, 28, "vit_tiny/8"}, Case{384, 16, 14, "vit_small/16"},
        Case{768, 16, 14, "vit_base/16"}}) {
    // Inference reads shapes and block indices only: one block plus a
    // blocks.11 entry stands for depth 12.
    io::TensorMap w =
        testing::DeterministicWeights(3, c.dim, 1, c.patch, c.grid);
    w["blocks.11.norm1.weight"] = w.at("blocks.0.norm1.weight");
    auto config = InferVitConfig(w);
    ASSERT_TRUE(config.ok()) << config.status();
    EXPECT_EQ(config->embed_dim, c.dim);
    EXPECT_EQ(config->num_heads, c.dim / 64);
    EXPECT_EQ(config->depth, 12);
    EXPECT_EQ(config->mlp_hidden, 4 * c.dim);
    EXPECT_EQ(config->patch_size, c.patch);
    EXPECT_EQ(config->pos_grid, c.grid);
    EXPECT_FLOAT_EQ(config->layer_norm_eps, 1e-6f);
    EXPECT_EQ(config->Name(), c.name);
  }
}

TEST(VitConfigTest, InfersDinov2HubArchitectures) {
  struct Case {
    int dim, depth, registers;
    const char* name;
  };
  for (const Case& c : {Case{384, 12, 0, "dinov2_vits14"},
                        Case{768, 12, 4, "dinov2_vitb14_reg"},
                        Case{1024, 24, 4, "dinov2_vitl14_reg"},
                        Case{384, 2, 4,
                             "dinov2(dim=384,depth=2,heads=6,"
                             "registers=4)/14"}}) {
    io::TensorMap w =
        testing::DeterministicDinov2Weights(3, c.dim, 1, 14, 37, c.registers);
    w[absl::StrCat("blocks.", c.depth - 1, ".norm1.weight")] =
        w.at("blocks.0.norm1.weight");
    auto config = InferVitConfig(w);
    ASSERT_TRUE(config.ok()) << config.status();
    EXPECT_TRUE(config->layer_scale);
    EXPECT_EQ(config->num_heads, c.dim / 64);
    EXPECT_EQ(config->pos_grid, 37);
    EXPECT_EQ(config->num_register_tokens, c.registers);
    // The hub's settings: offset 0.1 without registers, antialias with.
    EXPECT_EQ(config->interpolate_antialias, c.registers > 0);
    EXPECT_EQ(config->interpolate_offset, c.registers > 0 ? 0.0 : 0.1);
    EXPECT_EQ(config->VideoStd(), kImageNetStd);
    EXPECT_EQ(config->Name(), c.name);
  }
  // DINO keeps its video-segmentation std.
  auto dino = InferVitConfig(testing::DeterministicWeights(1, 64, 2, 8, 8));
  ASSERT_TRUE(dino.ok());
  EXPECT_FALSE(dino->layer_scale);
  EXPECT_EQ(dino->VideoStd(), kDavisStd);
}

TEST(VitConfigTest, ShallowModelIsNamedByItsShape) {
  auto config = InferVitConfig(testing::DeterministicWeights(1, 64, 2, 8, 8));
  ASSERT_TRUE(config.ok()) << config.status();
  EXPECT_EQ(config->Name(), "vit(dim=64,depth=2,heads=1)/8");
}

TEST(VitConfigTest, RejectsHugeBlockIndex) {
  io::TensorMap w = testing::DeterministicWeights(1, 64, 1, 8, 8);
  w["blocks.99999999999.norm1.weight"] = w.at("blocks.0.norm1.weight");
  EXPECT_EQ(InferVitConfig(w).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(VitConfigTest, InterpolationSettingsAreChecked) {
  VitConfig config;  // DINO's offset 0.1 without antialias
  EXPECT_TRUE(CheckInterpolationSettings(config).ok());
  config.interpolate_offset = 0.0;
  config.interpolate_antialias = true;  // DINOv2 with registers
  EXPECT_TRUE(CheckInterpolationSettings(config).ok());
  for (double offset : {-0.1, 1.0, std::nan("")}) {
    config.interpolate_offset = offset;
    config.interpolate_antialias = false;
    const absl::Status status = CheckInterpolationSettings(config);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << offset;
    EXPECT_NE(status.message().find("outside [0, 1)"), absl::string_view::npos)
        << status;
  }
  config.interpolate_offset = 0.1;
  config.interpolate_antialias = true;
  EXPECT_EQ(CheckInterpolationSettings(config).code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::vit
