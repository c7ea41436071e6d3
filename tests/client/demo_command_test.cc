// `transeg demo --model NAME` with the embedded server serving a small
// random-weight ViT (--model-dir): the report shows the mean CLS attention
// and its mask for the first keyframe, the bytes ExtractFeatures returned,
// which are the files `transeg attention` (vit::WriteAttentionMaps) writes
// for that frame and model.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "client/commands/commands.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/vit/attention_maps.h"
#include "core/vit/vit_model.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(DemoCommandTest, AServedVitPutsItsAttentionMapsInTheReport) {
  testing::ScopedTempDir dir;
  const fs::path models = dir.path() / "models";
  fs::create_directories(models);
  const fs::path weights = models / "mini.safetensors";
  fs::copy_file("tests/testdata/vit/mini_dino.safetensors", weights);
  const fs::path out = dir.path() / "demo";
  ASSERT_EQ(
      RunDemo({"--out", out.string(), "--data-dir",
               (dir.path() / "store").string(), "--model-dir", models.string(),
               "--model", "mini", "--no-davis", "--frames", "4", "--width",
               "64", "--height", "48", "--budget", "1", "--no-progress"}),
      0);
  const std::string html = ReadText(out / "report" / "index.html");
  std::smatch match;
  ASSERT_TRUE(std::regex_search(
      html, match, std::regex("<h3>Attention of mini, frame ([0-9]+)</h3>")))
      << html;
  const int frame = std::stoi(match[1].str());
  EXPECT_NE(html.find("model <code>mini</code>"), std::string::npos)
      << "mini propagated";

  // What `transeg attention` writes for that frame.
  std::vector<fs::path> frames;
  for (const auto& entry :
       fs::directory_iterator(out / "synthetic" / "images")) {
    if (entry.path().extension() == ".png") frames.push_back(entry.path());
  }
  std::sort(frames.begin(), frames.end());
  ASSERT_LT(frame, static_cast<int>(frames.size()));
  absl::StatusOr<std::unique_ptr<vit::VitModel>> model =
      vit::VitModel::Load(weights, {});
  ASSERT_TRUE(model.ok()) << model.status();
  absl::StatusOr<cv::Mat> bgr = io::ReadImageFile(frames[frame]);
  ASSERT_TRUE(bgr.ok()) << bgr.status();
  ASSERT_TRUE(
      vit::WriteAttentionMaps(**model, *bgr, {}, dir.path() / "maps").ok());
  for (const auto& [shown, written] :
       {std::pair<std::string, std::string>{"_attention.png", "mean.png"},
        {"_attention_mask.png", "mean_mask.png"}}) {
    fs::path page_png;
    for (const auto& entry : fs::directory_iterator(out / "report")) {
      if (entry.path().filename().string().ends_with(shown)) {
        page_png = entry.path();
      }
    }
    ASSERT_FALSE(page_png.empty()) << shown;
    EXPECT_NE(html.find(page_png.filename().string()), std::string::npos);
    absl::StatusOr<std::string> got = io::ReadFileBytes(page_png);
    absl::StatusOr<std::string> want =
        io::ReadFileBytes(dir.path() / "maps" / written);
    ASSERT_TRUE(got.ok() && want.ok()) << shown;
    EXPECT_TRUE(*got == *want) << shown;
  }
}

TEST(DemoCommandTest, AnUnknownModelFailsBeforeUploading) {
  testing::ScopedTempDir dir;
  EXPECT_NE(RunDemo({"--out", (dir.path() / "demo").string(), "--data-dir",
                     (dir.path() / "store").string(), "--model", "ghost",
                     "--no-davis", "--frames", "3", "--width", "64", "--height",
                     "48", "--no-progress"}),
            0);
}

}  // namespace
}  // namespace transeg::client
