// File: tests/client/local_selection_test.cc
//
// `transeg select`'s body (client/commands/local_selection.h), both forms
// (../shared/docs/cli-contract.md).
#include "client/commands/local_selection.h"

#include <fstream>
#include <random>

#include "core/data/synthetic.h"
#include "core/io/npy.h"
#include "core/selection/propagation_keyframes.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

using selection::FarthestPointSampling;
using selection::FpsOptions;

using ::testing::HasSubstr;

nlohmann::json ReadJson(const std::filesystem::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

TEST(SelectCommandTest, FeaturesFormWritesPicksAndScoresInPickOrder) {
  transeg::testing::ScopedTempDir tmp;
  std::mt19937 rng(4);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(30, 5);
  for (int i = 0; i < 150; ++i) x.data()[i] = g(rng);
  std::vector<float> e(30);
  for (int i = 0; i < 30; ++i) e[i] = 0.1f * static_cast<float>(i % 4);
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "f.npy", {30, 5}, x.data()).ok());
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "e.npy", {30}, e.data()).ok());

  SelectCommandOptions o;
  o.features = tmp.path() / "f.npy";
  o.uncertainty = tmp.path() / "e.npy";
  o.lambda = 2.0;
  o.first = 3;
  o.budget = 7;
  o.json_out = tmp.path() / "out.json";
  auto picks = RunSelectCommand(o);
  ASSERT_TRUE(picks.ok()) << picks.status();
  FpsOptions fps;
  fps.first = 3;
  fps.lambda = 2.0;
  auto want = FarthestPointSampling(x, e, 7, fps);
  ASSERT_TRUE(want.ok());
  const nlohmann::json j = ReadJson(o.json_out);
  ASSERT_EQ(j["picks"].size(), 7u);
  for (int k = 0; k < 7; ++k) {
    EXPECT_EQ(j["picks"][k].get<int>(), (*want)[k].index);
    EXPECT_DOUBLE_EQ(j["scores"][k].get<double>(), (*want)[k].score);
  }
  EXPECT_EQ(j["picks"][0].get<int>(), 3);
}

TEST(SelectCommandTest, FramesFormWithBuiltinDepthAndDinov2Models) {
  transeg::testing::ScopedTempDir tmp;
  auto seq = data::SyntheticSequence::Create(
      {.num_frames = 8, .width = 128, .height = 64, .seed = 3});
  ASSERT_TRUE(seq.ok());
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(
        cv::imwrite((tmp.path() / ("f" + std::to_string(i) + ".png")).string(),
                    seq->Frame(i)->image));
  }
  for (const std::string& model :
       {std::string("builtin"),
        std::string("tests/testdata/sde/tiny_monodepth.json"),
        std::string("tests/testdata/vit/mini2_hub.pth"),
        std::string("tests/testdata/vit/mini2_reg_hf.safetensors")}) {
    SelectCommandOptions o;
    o.strategy = SelectStrategy::kDiversity;
    o.model = model;
    o.frames = tmp.path();
    o.budget = 3;
    o.json_out = tmp.path() / "out.json";
    auto picks = RunSelectCommand(o);
    ASSERT_TRUE(picks.ok()) << model << ": " << picks.status();
    ASSERT_EQ(picks->size(), 3u);
    EXPECT_EQ((*picks)[0].index, 0);
    EXPECT_GT((*picks)[1].score, 0.0);
    EXPECT_EQ(ReadJson(o.json_out)["picks"].size(), 3u);
    // The default is eq. 2 (the CLI contract), the same picks.
    o.strategy.reset();
    auto defaults = RunSelectCommand(o);
    ASSERT_TRUE(defaults.ok()) << model << ": " << defaults.status();
    ASSERT_EQ(defaults->size(), 3u);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ((*defaults)[k].index, (*picks)[k].index) << model;
    }
    // The DP's keyframes, ascending, scored with their predicted error.
    o.strategy = SelectStrategy::kPropagation;
    picks = RunSelectCommand(o);
    ASSERT_TRUE(picks.ok()) << model << ": " << picks.status();
    ASSERT_EQ(picks->size(), 3u);
    EXPECT_LT((*picks)[0].index, (*picks)[1].index);
    EXPECT_LT((*picks)[1].index, (*picks)[2].index);
    EXPECT_GT((*picks)[0].score, 0.0);
    EXPECT_EQ((*picks)[0].diversity, 0.0);
  }
}

TEST(SelectCommandTest, PropagationEqualsCore) {
  transeg::testing::ScopedTempDir tmp;
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.0f, 1.0f);
  nn::RowMatrix x(25, 4);
  x.row(0).setZero();
  for (int t = 1; t < 25; ++t) {
    for (int c = 0; c < 4; ++c) x(t, c) = x(t - 1, c) + g(rng);
  }
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "f.npy", {25, 4}, x.data()).ok());
  SelectCommandOptions o;
  o.strategy = SelectStrategy::kPropagation;
  o.features = tmp.path() / "f.npy";
  o.budget = 4;
  o.json_out = tmp.path() / "out.json";
  for (std::optional<int> first : {std::optional<int>(), std::optional(11)}) {
    o.first = first;
    auto picks = RunSelectCommand(o);
    ASSERT_TRUE(picks.ok()) << picks.status();
    selection::PropagationKeyframeOptions dp;
    dp.first_new = first.value_or(-1);
    auto want = selection::SelectPropagationKeyframes(x, 4, dp);
    ASSERT_TRUE(want.ok());
    const nlohmann::json j = ReadJson(o.json_out);
    ASSERT_EQ(j["picks"].size(), 4u);
    for (int k = 0; k < 4; ++k) {
      EXPECT_EQ(j["picks"][k].get<int>(), want->added[k]);
      EXPECT_DOUBLE_EQ(j["scores"][k].get<double>(),
                       want->predicted_error.back());
    }
    if (first.has_value()) {
      EXPECT_EQ(std::count(want->added.begin(), want->added.end(), 11), 1);
    }
  }
  // Eq. 2 by name is FPS from --first.
  o.first = 3;
  o.strategy = SelectStrategy::kDiversity;
  auto fps = RunSelectCommand(o);
  ASSERT_TRUE(fps.ok()) << fps.status();
  FpsOptions options;
  options.first = 3;
  auto want = FarthestPointSampling(x, {}, 4, options);
  ASSERT_TRUE(want.ok());
  for (int k = 0; k < 4; ++k) EXPECT_EQ((*fps)[k].index, (*want)[k].index);
  EXPECT_EQ(*ParseSelectStrategy("propagation"), SelectStrategy::kPropagation);
  EXPECT_EQ(*ParseSelectStrategy("diversity_uncertainty"),
            SelectStrategy::kDiversityUncertainty);
  EXPECT_THAT(ParseSelectStrategy("best").status().message(),
              HasSubstr("'best'"));
}

TEST(SelectCommandTest, BadInvocations) {
  transeg::testing::ScopedTempDir tmp;
  SelectCommandOptions none;
  none.json_out = tmp.path() / "o.json";
  none.budget = 1;
  EXPECT_EQ(RunSelectCommand(none).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<float> v(6, 1.0f);
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "v.npy", {6}, v.data()).ok());
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "m.npy", {3, 2}, v.data()).ok());
  SelectCommandOptions o = none;
  o.features = tmp.path() / "v.npy";
  EXPECT_THAT(RunSelectCommand(o).status().message(), HasSubstr("2-D"));
  o.features = tmp.path() / "m.npy";
  o.budget = 4;
  EXPECT_THAT(RunSelectCommand(o).status().message(), HasSubstr("budget 4"));
  o.budget = 2;
  o.lambda = 1.0;
  EXPECT_THAT(RunSelectCommand(o).status().message(),
              HasSubstr("--uncertainty"));
  o.lambda = 0;
  // eq. 3's inputs with the other strategies, and eq. 3 without them.
  ASSERT_TRUE(io::WriteNpy(tmp.path() / "e3.npy", {3}, v.data()).ok());
  o.uncertainty = tmp.path() / "e3.npy";
  o.strategy = SelectStrategy::kPropagation;
  EXPECT_THAT(RunSelectCommand(o).status().message(),
              HasSubstr("diversity_uncertainty"));
  o.uncertainty.clear();
  o.strategy = SelectStrategy::kDiversityUncertainty;
  EXPECT_THAT(RunSelectCommand(o).status().message(),
              HasSubstr("needs --uncertainty"));
  o.strategy.reset();
  o.features = tmp.path() / "missing.npy";
  EXPECT_EQ(RunSelectCommand(o).status().code(), absl::StatusCode::kNotFound);
  SelectCommandOptions f = none;
  f.model = "builtin";
  f.frames = tmp.path() / "nope";
  EXPECT_EQ(RunSelectCommand(f).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace transeg::client
