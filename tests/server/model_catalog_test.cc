#include "server/model_catalog.h"

#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const fs::path kMiniVit = "tests/testdata/vit/mini_dino.safetensors";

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

TEST_F(ModelCatalogTest, ASwapLeavesEarlierSnapshotsServing) {
  AddVersion("1");
  ModelCatalog catalog(dir_);
  ASSERT_TRUE(catalog.Reload().ok());
  const std::shared_ptr<const ModelRegistry> in_flight = catalog.Current();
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
  const std::shared_ptr<const ModelRegistry> before = catalog.Current();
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
      {[&] { std::ofstream(v1 / "model.json") << R"({"kind": "sde"})"; },
       [&] { fs::remove(v1 / "model.json"); }, "kind \"sde\""},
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

}  // namespace
}  // namespace transeg::server
