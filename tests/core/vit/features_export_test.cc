// File: tests/core/vit/features_export_test.cc
#include "core/vit/features_export.h"

#include "absl/strings/str_cat.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/core/vit/deterministic_weights.h"
#include "tests/core/vit/golden.h"
#include "tests/testing/sample_data.h"

namespace transeg::vit {
namespace {

// Loads the model and the image, then WriteFeatures: `transeg features`
// (client/commands/local_vit.h) without the command.
absl::Status LoadAndWrite(const std::filesystem::path& model_path,
                          const std::filesystem::path& image_path,
                          const std::filesystem::path& out_dir,
                          const FeaturesOptions& options) {
  absl::StatusOr<std::unique_ptr<VitModel>> model =
      VitModel::Load(model_path, VitLoadOptions());
  if (!model.ok()) return model.status();
  absl::StatusOr<cv::Mat> image = io::ReadImageFile(image_path);
  if (!image.ok()) return image.status();
  return WriteFeatures(**model, *image, options, out_dir);
}

TEST(FeaturesExportTest, WritesTheCliContractFiles) {
  transeg::testing::ScopedTempDir dir;
  const cv::Mat image = testing::DeterministicImageBgr(104, 64, 80);
  ASSERT_TRUE(cv::imwrite((dir.path() / "frame.png").string(), image));
  FeaturesOptions options;
  options.attention = true;
  const std::filesystem::path out = dir.path() / "out" / "nested";
  absl::Status status = LoadAndWrite("tests/testdata/vit/mini_state_dict.pth",
                                     dir.path() / "frame.png", out, options);
  ASSERT_TRUE(status.ok()) << status;
  auto tokens = io::ReadNpy(out / "patch_tokens.npy");
  auto cls = io::ReadNpy(out / "cls_token.npy");
  auto attention = io::ReadNpy(out / "attention.npy");
  ASSERT_TRUE(tokens.ok() && cls.ok() && attention.ok());
  EXPECT_EQ(tokens->shape, (std::vector<int64_t>{80, 64}));
  EXPECT_EQ(cls->shape, (std::vector<int64_t>{64}));
  EXPECT_EQ(attention->shape, (std::vector<int64_t>{1, 81, 81}));
  // PNG is lossless, so these are the PyTorch golden outputs.
  auto golden = io::ReadNpy("tests/testdata/vit/mini_64x80_patch_tokens.npy");
  ASSERT_TRUE(golden.ok());
  double m = 0;
  for (size_t i = 0; i < golden->values.size(); ++i) {
    m = std::max(m, std::abs(double{tokens->values[i]} - golden->values[i]));
  }
  EXPECT_LE(m, 1e-4);
}

TEST(FeaturesExportTest, Dinov2WritesRegistersAndMatchesPyTorch) {
  // A DINOv2 model with registers in Hugging Face names; 70x98 is 5x7
  // patches of 14.
  transeg::testing::ScopedTempDir dir;
  const cv::Mat image = testing::DeterministicImageBgr(106, 70, 98);
  ASSERT_TRUE(cv::imwrite((dir.path() / "frame.png").string(), image));
  FeaturesOptions options;
  options.attention = true;
  absl::Status status =
      LoadAndWrite("tests/testdata/vit/mini2_reg_hf.safetensors",
                   dir.path() / "frame.png", dir.path(), options);
  ASSERT_TRUE(status.ok()) << status;
  for (const char* name :
       {"patch_tokens", "cls_token", "register_tokens", "attention"}) {
    auto written = io::ReadNpy(dir.path() / (std::string(name) + ".npy"));
    ASSERT_TRUE(written.ok()) << name;
    EXPECT_EQ(
        written->shape,
        testing::Golden(absl::StrCat("mini2_reg_70x98_", name, ".npy")).shape);
    testing::ExpectNearGolden(written->values.data(), written->values.size(),
                              absl::StrCat("mini2_reg_70x98_", name, ".npy"));
  }
}

TEST(FeaturesExportTest, ResizeAndNoAttentionFile) {
  FeaturesOptions options;
  options.resize_height = 48;
  options.resize_width = 40;
  auto model =
      VitModel::FromTensors(testing::DeterministicWeights(1, 64, 2, 8, 8));
  ASSERT_TRUE(model.ok());
  transeg::testing::ScopedTempDir dir;
  ASSERT_TRUE(WriteFeatures(**model, testing::DeterministicImageBgr(1, 30, 30),
                            options, dir.path())
                  .ok());
  auto tokens = io::ReadNpy(dir.path() / "patch_tokens.npy");
  ASSERT_TRUE(tokens.ok());
  EXPECT_EQ(tokens->shape, (std::vector<int64_t>{6 * 5, 64}));
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "attention.npy"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "register_tokens.npy"));
}

}  // namespace
}  // namespace transeg::vit
