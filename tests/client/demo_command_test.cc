// `transeg demo` run as the CLI runs it (RunDemo with the words of a command
// line), embedded, on a small synthetic sequence and, with the sample data,
// RUGD creek: the picks are the service's default strategy (least predicted
// propagation error), the baseline sequence holds the evenly spaced
// keyframes, and the report shows both scores.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "client/commands/commands.h"
#include "core/store/sqlite_store.h"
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

}  // namespace
}  // namespace transeg::client
