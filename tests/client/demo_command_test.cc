// `transeg demo` run as the CLI runs it (RunDemo with the words of a command
// line), embedded:
//   - on a small synthetic sequence and, with the sample data, RUGD creek:
//     the picks are the service's default strategy (least predicted
//     propagation error), the baseline sequence holds the evenly spaced
//     keyframes, and the report shows both scores;
//   - with --model NAME naming a small random-weight ViT served by the
//     embedded server (--model-dir): the report shows the mean CLS attention
//     and its mask for the first keyframe, the bytes ExtractFeatures
//     returned, which are the files `transeg attention`
//     (vit::WriteAttentionMaps) writes for that frame and model.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/commands/commands.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/store/sqlite_store.h"
#include "core/vit/attention_maps.h"
#include "core/vit/vit_model.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::vector<int64_t> Indices(const std::vector<store::MaskRecord>& masks) {
  std::vector<int64_t> out;
  for (const store::MaskRecord& m : masks) out.push_back(m.index);
  return out;
}

TEST(DemoCommandTest, DefaultPicksUniformBaselineAndRugdCreek) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  testing::ScopedTempDir tmp;
  const fs::path store_dir = tmp.path() / "store";
  ASSERT_EQ(RunDemo({"--out", (tmp.path() / "demo").string(), "--data-dir",
                     store_dir.string(), "--frames", "8", "--width", "160",
                     "--height", "96", "--no-davis", "--rugd",
                     (data / "rugd-creek").string(), "--no-progress"}),
            0);
  auto store = store::OpenSqliteStore({.data_dir = store_dir});
  ASSERT_TRUE(store.ok()) << store.status();
  const std::string synthetic = "demo-offroad-seed1-160x96-8f-d50";
  for (const auto& [id, frames] :
       {std::pair<std::string, int64_t>{synthetic, 8},
        std::pair<std::string, int64_t>{"demo-rugd-creek", 24}}) {
    SCOPED_TRACE(id);
    // The picks: SelectFrames' default strategy, annotated as they are.
    auto picks = (*store)->ListPicks(id);
    ASSERT_TRUE(picks.ok()) << picks.status();
    ASSERT_EQ(picks->size(), 3u);
    std::vector<int64_t> picked;
    for (const store::PickRecord& p : *picks) {
      EXPECT_EQ(p.strategy, "propagation");
      picked.push_back(p.index);
    }
    auto annotated = (*store)->ListMasks(id, store::MaskKind::kAnnotation);
    ASSERT_TRUE(annotated.ok());
    EXPECT_EQ(Indices(*annotated), picked);
    // The baseline: frames i * n / 3 of a copy, no picks of its own.
    const std::string uniform = id + "-uniform";
    auto baseline = (*store)->ListMasks(uniform, store::MaskKind::kAnnotation);
    ASSERT_TRUE(baseline.ok()) << baseline.status();
    EXPECT_EQ(Indices(*baseline),
              (std::vector<int64_t>{0, frames / 3, 2 * frames / 3}));
    EXPECT_TRUE((*store)->ListPicks(uniform)->empty());
    // Both propagated to every frame.
    EXPECT_EQ((*store)->ListMasks(id, store::MaskKind::kPrediction)->size(),
              static_cast<size_t>(frames));
    EXPECT_EQ(
        (*store)->ListMasks(uniform, store::MaskKind::kPrediction)->size(),
        static_cast<size_t>(frames));
  }
  const std::string html = ReadText(tmp.path() / "demo/report/index.html");
  EXPECT_THAT(html, HasSubstr("<th>evenly spaced keyframes</th>"));
  EXPECT_THAT(html, HasSubstr("<h2>demo-rugd-creek</h2>"));
  EXPECT_THAT(html, HasSubstr("RUGD creek"));
  EXPECT_THAT(html, HasSubstr("Baseline, evenly spaced keyframes (frame "
                              "i&middot;n/K): 0, 8, 16, propagated the same "
                              "way: mIoU "));
  EXPECT_THAT(html, HasSubstr("Baseline, evenly spaced keyframes (frame "
                              "i&middot;n/K): 0, 2, 5, propagated"));
}

TEST(DemoCommandTest, AServedVitPutsItsAttentionMapsInTheReport) {
  testing::ScopedTempDir dir;
  const fs::path models = dir.path() / "models";
  fs::create_directories(models);
  const fs::path weights = models / "mini.safetensors";
  fs::copy_file("tests/testdata/vit/mini_dino.safetensors", weights);
  const fs::path out = dir.path() / "demo";
  ASSERT_EQ(RunDemo({"--out", out.string(), "--data-dir",
                     (dir.path() / "store").string(), "--model-dir",
                     models.string(), "--model", "mini", "--no-davis",
                     "--no-rugd", "--frames", "4", "--width", "64", "--height",
                     "48", "--budget", "1", "--no-progress"}),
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

// The picks of the sequence `id` in `store_dir`, in pick order.
std::vector<int64_t> PicksIn(const fs::path& store_dir, const std::string& id) {
  auto store = store::OpenSqliteStore({.data_dir = store_dir});
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return {};
  auto picks = (*store)->ListPicks(id);
  EXPECT_TRUE(picks.ok()) << picks.status();
  std::vector<int64_t> out;
  if (!picks.ok()) return out;
  for (const store::PickRecord& p : *picks) out.push_back(p.index);
  return out;
}

TEST(DemoCommandTest, ARerunRepeatsItsPicksAndAnnotationsOutsideThemAreNamed) {
  testing::ScopedTempDir tmp;
  const fs::path store_dir = tmp.path() / "store";
  const fs::path out = tmp.path() / "demo";
  const std::vector<std::string> args = {
      "--out",      out.string(), "--data-dir",   store_dir.string(),
      "--frames",   "8",          "--width",      "96",
      "--height",   "64",         "--budget",     "2",
      "--no-davis", "--no-rugd",  "--no-progress"};
  const std::string id = "demo-offroad-seed1-96x64-8f-d50";
  const std::string note = "Not a fresh choice:";
  ASSERT_EQ(RunDemo(args), 0);
  const std::vector<int64_t> first = PicksIn(store_dir, id);
  ASSERT_EQ(first.size(), 2u);
  EXPECT_EQ(ReadText(out / "report/index.html").find(note), std::string::npos);
  // A re-run replaces round 0 with the same picks: its own annotations do
  // not seed it.
  ASSERT_EQ(RunDemo(args), 0);
  EXPECT_EQ(PicksIn(store_dir, id), first);
  EXPECT_EQ(ReadText(out / "report/index.html").find(note), std::string::npos);

  // An annotation of a frame that is no pick (its ground truth, pushed by
  // hand) seeds the next selection, and the report says so.
  int64_t extra = 0;
  while (std::count(first.begin(), first.end(), extra)) ++extra;
  {
    auto store = store::OpenSqliteStore({.data_dir = store_dir});
    ASSERT_TRUE(store.ok()) << store.status();
    auto gt = (*store)->ReadMask(id, extra, store::MaskKind::kGroundTruth);
    ASSERT_TRUE(gt.ok()) << gt.status();
    auto records = (*store)->ListMasks(id, store::MaskKind::kGroundTruth);
    ASSERT_TRUE(records.ok() && !records->empty());
    store::MaskUpload mask;
    mask.sequence_id = id;
    mask.index = extra;
    mask.png = *gt;
    mask.ontology = records->front().ontology;
    mask.author = "by hand";
    ASSERT_TRUE((*store)->PutMask(mask).ok());
  }
  ASSERT_EQ(RunDemo(args), 0);
  const std::vector<int64_t> around = PicksIn(store_dir, id);
  EXPECT_EQ(around.size(), 2u);
  EXPECT_EQ(std::count(around.begin(), around.end(), extra), 0);
  EXPECT_THAT(ReadText(out / "report/index.html"),
              HasSubstr(absl::StrCat("<strong>", note,
                                     "</strong> annotated before this run "
                                     "but not picked: ",
                                     extra, ".")));
}

TEST(DemoCommandTest, AnUnknownModelFailsBeforeUploading) {
  testing::ScopedTempDir dir;
  EXPECT_NE(RunDemo({"--out", (dir.path() / "demo").string(), "--data-dir",
                     (dir.path() / "store").string(), "--model", "ghost",
                     "--no-davis", "--no-rugd", "--frames", "3", "--width",
                     "64", "--height", "48", "--no-progress"}),
            0);
}

}  // namespace
}  // namespace transeg::client
