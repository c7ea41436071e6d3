// File: tests/core/vit/vit_config_test.cc
#include "core/vit/vit_config.h"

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

}  // namespace
}  // namespace transeg::vit
