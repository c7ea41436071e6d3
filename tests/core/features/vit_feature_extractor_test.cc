// File: tests/core/features/vit_feature_extractor_test.cc
#include "core/features/vit_feature_extractor.h"

#include "gtest/gtest.h"
#include "tests/core/vit/deterministic_weights.h"

namespace transeg::features {
namespace {

TEST(VitFeatureExtractorTest, PatchTokensAndClsOfTheModel) {
  auto model = vit::VitModel::FromTensors(
      vit::testing::DeterministicWeights(5, 64, 2, 8, 4));
  ASSERT_TRUE(model.ok()) << model.status();
  auto reference = vit::VitModel::FromTensors(
      vit::testing::DeterministicWeights(5, 64, 2, 8, 4));
  ASSERT_TRUE(reference.ok());
  const cv::Mat image = vit::testing::DeterministicImageBgr(3, 40, 56);
  auto extractor = VitFeatureExtractor::FromModel(std::move(*model));
  ASSERT_TRUE(extractor.ok()) << extractor.status();
  EXPECT_EQ((*extractor)->patch_size(), 8);
  EXPECT_EQ((*extractor)->dim(), 64);
  auto map = (*extractor)->Extract(image);
  ASSERT_TRUE(map.ok()) << map.status();
  vit::ForwardOptions forward;
  forward.preprocess.std = vit::kDavisStd;
  auto out = (*reference)->Forward(image, forward);
  ASSERT_TRUE(out.ok());
  EXPECT_EQ(map->grid_h, 5);
  EXPECT_EQ(map->grid_w, 7);
  EXPECT_EQ(map->patch_size, 8);
  EXPECT_EQ((map->patches - out->patch_tokens).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ((map->global - out->cls_token).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(VitFeatureExtractorTest, Dinov2UsesImageNetStdAndLeavesRegistersOut) {
  auto make = [] {
    return vit::VitModel::FromTensors(
        vit::testing::DeterministicDinov2Weights(5, 64, 2, 14, 4, 4));
  };
  auto model = make();
  ASSERT_TRUE(model.ok()) << model.status();
  auto reference = make();
  ASSERT_TRUE(reference.ok());
  const cv::Mat image = vit::testing::DeterministicImageBgr(3, 60, 90);
  auto extractor = VitFeatureExtractor::FromModel(std::move(*model));
  ASSERT_TRUE(extractor.ok()) << extractor.status();
  EXPECT_EQ((*extractor)->patch_size(), 14);
  auto map = (*extractor)->Extract(image);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->grid_h, 4);  // 60x90 is cropped to 56x84
  EXPECT_EQ(map->grid_w, 6);
  vit::ForwardOptions forward;
  forward.preprocess.std = vit::kImageNetStd;
  auto out = (*reference)->Forward(image, forward);
  ASSERT_TRUE(out.ok());
  EXPECT_EQ(map->patches, out->patch_tokens);
  EXPECT_EQ(map->global, out->cls_token);
  // DINO's 0.228 would give other features: the choice is visible.
  forward.preprocess.std = vit::kDavisStd;
  auto davis = (*reference)->Forward(image, forward);
  ASSERT_TRUE(davis.ok());
  EXPECT_GT((davis->patch_tokens - map->patches).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(VitFeatureExtractorTest, BorrowedModelGivesTheOwnedModelsFeatures) {
  auto model = vit::VitModel::FromTensors(
      vit::testing::DeterministicWeights(5, 64, 2, 8, 4));
  ASSERT_TRUE(model.ok()) << model.status();
  const cv::Mat image = vit::testing::DeterministicImageBgr(4, 40, 56);
  auto borrowed = VitFeatureExtractor::FromBorrowedModel(model->get());
  ASSERT_TRUE(borrowed.ok()) << borrowed.status();
  auto from_borrowed = (*borrowed)->Extract(image);
  ASSERT_TRUE(from_borrowed.ok()) << from_borrowed.status();
  auto owned = VitFeatureExtractor::FromModel(std::move(*model));
  ASSERT_TRUE(owned.ok());
  auto from_owned = (*owned)->Extract(image);
  ASSERT_TRUE(from_owned.ok());
  EXPECT_EQ(
      (from_borrowed->patches - from_owned->patches).cwiseAbs().maxCoeff(),
      0.0f);
  EXPECT_EQ((from_borrowed->global - from_owned->global).cwiseAbs().maxCoeff(),
            0.0f);
}

TEST(VitFeatureExtractorTest, RejectsNullModel) {
  EXPECT_FALSE(VitFeatureExtractor::FromModel(nullptr).ok());
  EXPECT_FALSE(VitFeatureExtractor::FromBorrowedModel(nullptr).ok());
}

}  // namespace
}  // namespace transeg::features
