#include "server/models/model_catalog.h"

#include <fstream>
#include <functional>
#include <string>

#include "core/vit/vit_model.h"
#include "core/vit/vit_weights.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "opencv2/core.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const fs::path kMiniVit = "tests/testdata/vit/mini_dino.safetensors";
const fs::path kTinySde = "tests/testdata/sde/tiny_monodepth";

// The mini ViT's weights with the file's last float (a parameter of the
// final norm) set to NaN: it loads, and only the self-check can tell.
void WriteNanWeights(const fs::path& path) {
  fs::copy_file(kMiniVit, path, fs::copy_options::overwrite_existing);
  std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
  file.seekp(-4, std::ios::end);
  const char nan[4] = {0x00, 0x00, static_cast<char>(0xc0), 0x7f};
  file.write(nan, 4);
}

class ModelCatalogTest : public ::testing::Test {
 protected:
  // Puts the mini ViT at <dir>/mini/<version>/weights.safetensors.
  void AddVersion(const std::string& version) {
    fs::create_directories(dir_ / "mini" / version);
    fs::copy_file(kMiniVit, dir_ / "mini" / version / "weights.safetensors");
  }
  // Puts the tiny monodepth at <dir>/depth/<version>/ (model.json of kind
  // sde, sde.json naming net.onnx); `edit` changes the config first.
  void AddSdeVersion(const std::string& version,
                     const std::function<void(nlohmann::json*)>& edit = {}) {
    const fs::path folder = dir_ / "depth" / version;
    fs::create_directories(folder);
    fs::copy_file(kTinySde.string() + ".onnx", folder / "net.onnx");
    nlohmann::json config = nlohmann::json::parse(
        std::ifstream(kTinySde.string() + ".json"), nullptr, false);
    ASSERT_TRUE(config.is_object());
    config["onnx"] = "net.onnx";
    if (edit) edit(&config);
    std::ofstream(folder / "sde.json") << config.dump();
    std::ofstream(folder / "model.json") << R"({"kind": "sde"})";
  }
  std::string ServedSdeLabel(const ModelCatalog& catalog) {
    absl::StatusOr<const ServedSde*> sde = catalog.Current()->FindSde("depth");
    return sde.ok() ? (*sde)->label : std::string(sde.status().message());
  }
  std::string Served(const ModelCatalog& catalog) {
    absl::StatusOr<const ServedVit*> vit = catalog.Current()->FindVit("mini");
    return vit.ok() ? (*vit)->label : std::string(vit.status().message());
  }

  testing::ScopedTempDir temp_;
  const fs::path dir_ = temp_.path() / "models";
};

TEST_F(ModelCatalogTest, ServesTheHighestVersionOrTheActiveOne) {
  AddVersion("2");
  AddVersion("10");
  fs::copy_file(kMiniVit, dir_ / "flat.safetensors");
  ModelCatalog catalog(dir_);
  EXPECT_FALSE(catalog.loaded());
  // Before the first load a ViT is UNAVAILABLE, not unknown.
  EXPECT_EQ(catalog.Current()->FindVit("mini").status().code(),
            absl::StatusCode::kUnavailable);
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_TRUE(catalog.loaded());
  EXPECT_EQ(Served(catalog), "mini@10");  // 10 > 2 as numbers
  EXPECT_EQ((*catalog.Current()->FindVit("flat"))->label, "flat");
  std::ofstream(dir_ / "mini" / "ACTIVE") << "2\n";
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(Served(catalog), "mini@2");
  EXPECT_EQ(catalog.Current()->FindVit("ghost").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(ModelCatalogTest, ServesDinov2FilesOfBothNamings) {
  // A hub .pth without registers and Hugging Face safetensors with them.
  fs::create_directories(dir_ / "reg" / "1");
  fs::copy_file("tests/testdata/vit/mini2_reg_hf.safetensors",
                dir_ / "reg" / "1" / "model.safetensors");
  std::ofstream(dir_ / "reg" / "1" / "model.json") << R"({"patch": 14})";
  fs::copy_file("tests/testdata/vit/mini2_hub.pth", dir_ / "hub.pth");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  for (const auto& [name, registers] :
       {std::pair<std::string, int>{"reg", 4}, {"hub", 0}}) {
    absl::StatusOr<const ServedVit*> vit = catalog.Current()->FindVit(name);
    ASSERT_TRUE(vit.ok()) << name << ": " << vit.status();
    EXPECT_EQ((*vit)->model->config().patch_size, 14) << name;
    EXPECT_EQ((*vit)->model->config().num_register_tokens, registers) << name;
  }
}

TEST_F(ModelCatalogTest, ASwapLeavesEarlierSnapshotsServing) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  const std::shared_ptr<const ServedModels> in_flight = catalog.Current();
  AddVersion("2");
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(Served(catalog), "mini@2");
  // A request that started before the swap still holds version 1, alive.
  const ServedVit* old = *in_flight->FindVit("mini");
  EXPECT_EQ(old->label, "mini@1");
  EXPECT_TRUE(
      old->model->Forward(cv::Mat(16, 16, CV_8UC3, cv::Scalar(9, 99, 199)), {})
          .ok());
  // An unchanged version is shared, not reloaded.
  const std::shared_ptr<const ServedModels> before = catalog.Current();
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ((*before->FindVit("mini"))->model,
            (*catalog.Current()->FindVit("mini"))->model);
}

TEST_F(ModelCatalogTest, ABadVersionIsRefusedAndThePreviousKeepsServing) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());

  fs::create_directories(dir_ / "mini" / "2");
  std::ofstream(dir_ / "mini" / "2" / "weights.safetensors") << "not weights";
  absl::Status reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("mini/2/weights"));
  EXPECT_EQ(Served(catalog), "mini@1");
  ASSERT_EQ(catalog.States().size(), 1u);
  EXPECT_EQ(catalog.States()[0].version, "1");
  EXPECT_EQ(catalog.States()[0].refused_version, "2");

  // Weights that load but compute NaN fail the self-check.
  fs::remove_all(dir_ / "mini" / "2");
  fs::create_directories(dir_ / "mini" / "3");
  WriteNanWeights(dir_ / "mini" / "3" / "weights.safetensors");
  reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("non-finite"));
  EXPECT_EQ(Served(catalog), "mini@1");

  // A declared patch size the weights do not have.
  fs::remove_all(dir_ / "mini" / "3");
  AddVersion("4");
  std::ofstream(dir_ / "mini" / "4" / "model.json")
      << R"({"kind": "vit", "patch": 14})";
  reloaded = catalog.Reload();
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("declares patch 14"));
  EXPECT_EQ(Served(catalog), "mini@1");

  // Fixed: version 4 serves.
  std::ofstream(dir_ / "mini" / "4" / "model.json") << R"({"kind": "vit"})";
  EXPECT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(Served(catalog), "mini@4");
  EXPECT_EQ(catalog.States()[0].refused_version, "");
}

TEST_F(ModelCatalogTest, ModelJsonInterpolationSettingsOverrideTheInferred) {
  // The DINOv2-with-registers test model infers offset 0 with antialias;
  // its model.json states the settings of the models without registers.
  const fs::path weights = "tests/testdata/vit/mini2_reg_hf.safetensors";
  fs::create_directories(dir_ / "reg" / "1");
  fs::copy_file(weights, dir_ / "reg" / "1" / "model.safetensors");
  std::ofstream(dir_ / "reg" / "1" / "model.json")
      << R"({"interpolate_offset": 0.1, "interpolate_antialias": false})";
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  absl::StatusOr<const ServedVit*> served = catalog.Current()->FindVit("reg");
  ASSERT_TRUE(served.ok()) << served.status();
  const vit::VitModel& model = *(*served)->model;
  EXPECT_EQ(model.config().interpolate_offset, 0.1);
  EXPECT_FALSE(model.config().interpolate_antialias);

  // The same weights with the settings set on their config directly, and
  // as inferred.
  absl::StatusOr<io::TensorMap> tensors = vit::ReadWeightFile(weights, {});
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  absl::StatusOr<vit::VitWeights> direct_weights =
      vit::VitWeightsFromTensors(*std::move(tensors));
  ASSERT_TRUE(direct_weights.ok()) << direct_weights.status();
  direct_weights->config.interpolate_offset = 0.1;
  direct_weights->config.interpolate_antialias = false;
  absl::StatusOr<std::unique_ptr<vit::VitModel>> direct =
      vit::VitModel::FromWeights(*std::move(direct_weights));
  ASSERT_TRUE(direct.ok()) << direct.status();
  absl::StatusOr<std::unique_ptr<vit::VitModel>> inferred =
      vit::VitModel::Load(weights, {});
  ASSERT_TRUE(inferred.ok()) << inferred.status();
  EXPECT_TRUE((*inferred)->config().interpolate_antialias);

  // 5 x 7 patches of 14: the position embedding is interpolated.
  cv::Mat image(70, 98, CV_8UC3);
  cv::RNG(17).fill(image, cv::RNG::UNIFORM, 0, 256);
  absl::StatusOr<vit::VitOutput> out = model.Forward(image, {});
  absl::StatusOr<vit::VitOutput> expected = (*direct)->Forward(image, {});
  absl::StatusOr<vit::VitOutput> as_inferred = (*inferred)->Forward(image, {});
  ASSERT_TRUE(out.ok() && expected.ok() && as_inferred.ok());
  ASSERT_EQ(out->grid_h * out->grid_w, 35);
  EXPECT_EQ(out->patch_tokens, expected->patch_tokens);
  EXPECT_EQ(out->cls_token, expected->cls_token);
  EXPECT_EQ(out->register_tokens, expected->register_tokens);
  EXPECT_GT(
      (out->patch_tokens - as_inferred->patch_tokens).cwiseAbs().maxCoeff(),
      1e-3f);
}

TEST_F(ModelCatalogTest, AnUnsupportedInterpolationIsRefused) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  // DINO infers offset 0.1; antialias needs offset 0.
  AddVersion("2");
  std::ofstream(dir_ / "mini" / "2" / "model.json")
      << R"({"interpolate_antialias": true})";
  absl::Status reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()),
              HasSubstr("interpolate_antialias with interpolate_offset 0.1 is "
                        "not supported"));
  EXPECT_EQ(Served(catalog), "mini@1");
  // Stating both serves it.
  AddVersion("3");
  std::ofstream(dir_ / "mini" / "3" / "model.json")
      << R"({"interpolate_offset": 0, "interpolate_antialias": true})";
  EXPECT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(Served(catalog), "mini@3");
  EXPECT_TRUE((*catalog.Current()->FindVit("mini"))
                  ->model->config()
                  .interpolate_antialias);
}

TEST_F(ModelCatalogTest, LayoutErrorsChangeNothing) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  struct Case {
    std::function<void()> break_it;
    std::function<void()> undo;
    const char* expected;
  };
  const fs::path v1 = dir_ / "mini" / "1";
  const Case cases[] = {
      {[&] { std::ofstream(dir_ / "mini" / "ACTIVE") << "7"; },
       [&] { fs::remove(dir_ / "mini" / "ACTIVE"); }, "names version \"7\""},
      {[&] { fs::copy_file(kMiniVit, v1 / "second.safetensors"); },
       [&] { fs::remove(v1 / "second.safetensors"); }, "holds 2 weight files"},
      {[&] { std::ofstream(v1 / "model.json") << R"({"kind": "onnx"})"; },
       [&] { fs::remove(v1 / "model.json"); }, "kind \"onnx\""},
      {[&] { std::ofstream(v1 / "model.json") << R"({"kind": "sde"})"; },
       [&] { fs::remove(v1 / "model.json"); }, "without sde.json"},
      {[&] {
         std::ofstream(v1 / "model.json") << R"({"interpolate_offset": 1})";
       },
       [&] { fs::remove(v1 / "model.json"); },
       "\"interpolate_offset\" must be a number in [0, 1), not 1"},
      {[&] {
         std::ofstream(v1 / "model.json") << R"({"interpolate_offset": -0.1})";
       },
       [&] { fs::remove(v1 / "model.json"); }, "not -0.1"},
      {[&] {
         std::ofstream(v1 / "model.json") << R"({"interpolate_offset": "0.1"})";
       },
       [&] { fs::remove(v1 / "model.json"); }, "not \"0.1\""},
      {[&] {
         std::ofstream(v1 / "model.json")
             << R"({"interpolate_antialias": "yes"})";
       },
       [&] { fs::remove(v1 / "model.json"); },
       "\"interpolate_antialias\" must be true or false"},
      {[&] {
         std::ofstream(v1 / "model.json")
             << R"({"kind": "sde", "interpolate_antialias": true})";
       },
       [&] { fs::remove(v1 / "model.json"); },
       "\"interpolate_antialias\" applies to ViT models only"},
      {[&] { fs::copy_file(kMiniVit, dir_ / "mini.safetensors"); },
       [&] { fs::remove(dir_ / "mini.safetensors"); },
       "both give the model name"},
      {[&] { fs::copy_file(kMiniVit, dir_ / "builtin.pth"); },
       [&] { fs::remove(dir_ / "builtin.pth"); }, "reserved"},
  };
  for (const Case& c : cases) {
    c.break_it();
    const absl::Status reloaded = catalog.Reload();
    EXPECT_EQ(reloaded.code(), absl::StatusCode::kInvalidArgument)
        << c.expected;
    EXPECT_THAT(std::string(reloaded.message()), HasSubstr(c.expected));
    EXPECT_EQ(Served(catalog), "mini@1") << c.expected;
    c.undo();
  }
  fs::remove_all(dir_);
  EXPECT_EQ(catalog.Reload().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(Served(catalog), "mini@1");
}

TEST_F(ModelCatalogTest, AnSdeVersionIsServedNextToTheVitsAndSwapsOnReload) {
  AddVersion("1");
  AddSdeVersion("1");
  ModelCatalog catalog(dir_);
  EXPECT_EQ(catalog.Current()->FindSde("depth").status().code(),
            absl::StatusCode::kUnavailable);
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(ServedSdeLabel(catalog), "depth@1");
  EXPECT_EQ(Served(catalog), "mini@1");
  const std::vector<ModelState> states = catalog.States();
  ASSERT_EQ(states.size(), 2u);
  EXPECT_EQ(states[0].name, "depth");
  EXPECT_EQ(states[0].kind, ModelKind::kSde);
  EXPECT_EQ(states[0].file, dir_ / "depth" / "1" / "sde.json");
  EXPECT_EQ(states[1].kind, ModelKind::kVit);
  EXPECT_THAT(catalog.Current()->SdeNames(), ::testing::ElementsAre("depth"));
  // Each kind is found only as itself, the kind named.
  const absl::Status as_vit = catalog.Current()->FindVit("depth").status();
  EXPECT_EQ(as_vit.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(as_vit.message()), HasSubstr("kind \"sde\""));
  const absl::Status as_sde = catalog.Current()->FindSde("mini").status();
  EXPECT_EQ(as_sde.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(as_sde.message()), HasSubstr("kind \"vit\""));
  const absl::Status ghost = catalog.Current()->FindSde("ghost").status();
  EXPECT_EQ(ghost.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(ghost.message()), HasSubstr("available: depth"));

  // The served network runs, at the configured input size.
  const std::shared_ptr<const ServedModels> in_flight = catalog.Current();
  const ServedSde* one = *in_flight->FindSde("depth");
  absl::StatusOr<sde::DepthOutput> out =
      one->network->Run(cv::Mat(48, 80, CV_8UC3, cv::Scalar(20, 90, 160)));
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->disparity.cols, 128);
  EXPECT_EQ(out->disparity.rows, 64);

  // A new version swaps in; the earlier snapshot keeps version 1.
  AddSdeVersion("2");
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(ServedSdeLabel(catalog), "depth@2");
  EXPECT_EQ((*in_flight->FindSde("depth"))->label, "depth@1");
  EXPECT_NE((*catalog.Current()->FindSde("depth"))->network, one->network);
  // Unchanged: shared, not reloaded.
  const std::shared_ptr<const ServedModels> before = catalog.Current();
  ASSERT_TRUE(catalog.Reload().ok());
  EXPECT_EQ((*before->FindSde("depth"))->network,
            (*catalog.Current()->FindSde("depth"))->network);
}

TEST_F(ModelCatalogTest, ABrokenSdeVersionIsRefusedAndThePreviousKeepsServing) {
  AddSdeVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());

  // An ONNX file that is no model.
  AddSdeVersion("2");
  std::ofstream(dir_ / "depth" / "2" / "net.onnx", std::ios::trunc)
      << "not an onnx graph";
  absl::Status reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("depth/2/sde.json"));
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("net.onnx"));
  EXPECT_EQ(ServedSdeLabel(catalog), "depth@1");
  ASSERT_EQ(catalog.States().size(), 1u);
  EXPECT_EQ(catalog.States()[0].version, "1");
  EXPECT_EQ(catalog.States()[0].refused_version, "2");
  EXPECT_EQ(catalog.States()[0].kind, ModelKind::kSde);

  // A config naming an output the graph lacks.
  fs::remove_all(dir_ / "depth" / "2");
  AddSdeVersion("3", [](nlohmann::json* config) {
    (*config)["feature_output"] = "no_such_output";
  });
  reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("depth/3/sde.json"));
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("no_such_output"));
  EXPECT_EQ(ServedSdeLabel(catalog), "depth@1");
  EXPECT_EQ(catalog.States()[0].refused_version, "3");

  // A good version 4 serves.
  AddSdeVersion("4");
  fs::remove_all(dir_ / "depth" / "3");
  EXPECT_TRUE(catalog.Reload().ok());
  EXPECT_EQ(ServedSdeLabel(catalog), "depth@4");
  EXPECT_EQ(catalog.States()[0].refused_version, "");
}

TEST_F(ModelCatalogTest, ARefusedVersionOfAnotherKindLeavesThePreviousServing) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  ASSERT_EQ(Served(catalog), "mini@1");

  // "mini" version 2 is an sde model whose ONNX file is no graph.
  const fs::path folder = dir_ / "mini" / "2";
  fs::create_directories(folder);
  std::ofstream(folder / "net.onnx") << "not an onnx graph";
  std::ofstream(folder / "sde.json")
      << R"({"onnx": "net.onnx", "input_width": 64, "input_height": 32})";
  std::ofstream(folder / "model.json") << R"({"kind": "sde"})";
  const absl::Status reloaded = catalog.Reload();
  EXPECT_EQ(reloaded.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(reloaded.message()), HasSubstr("mini/2/sde.json"));
  EXPECT_EQ(Served(catalog), "mini@1");
  ASSERT_EQ(catalog.States().size(), 1u);
  EXPECT_EQ(catalog.States()[0].kind, ModelKind::kVit);
  EXPECT_EQ(catalog.States()[0].version, "1");
  EXPECT_EQ(catalog.States()[0].refused_version, "2");
}

}  // namespace
}  // namespace transeg::server
