#include "client/io/demo_report.h"

#include <fstream>
#include <sstream>
#include <string>

#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// A 10-frame RELLIS-train sequence: class 0 on top, class 1 below; the
// prediction gets the last frame's bottom half wrong (class 2).
DemoSequenceResult SmallResult() {
  DemoSequenceResult r;
  r.sequence_id = "demo-<seq>";
  r.source = "unit test";
  r.ontology = data::Ontology::FindBuiltin("rellis-train");
  r.model = "builtin";
  r.keyframes = {0, 7};
  for (int i = 0; i < 10; ++i) {
    r.frames.push_back(cv::Mat(40, 60, CV_8UC3, cv::Scalar(20 * i, 80, 160)));
    cv::Mat gt(40, 60, CV_8UC1, cv::Scalar(0));
    gt.rowRange(20, 40).setTo(1);
    r.ground_truth.push_back(gt);
    cv::Mat pred = gt.clone();
    if (i == 9) pred.rowRange(20, 40).setTo(2);
    r.predictions.push_back(pred);
  }
  r.score.set_miou(0.75);
  r.score.set_pixel_accuracy(0.95);
  r.score.set_frames(10);
  v1::ClassScore* c = r.score.add_per_class();
  c->set_class_id(0);
  c->set_name("dirt");
  c->set_iou(1.0);
  c->set_gt_pixels(12000);
  c = r.score.add_per_class();
  c->set_class_id(1);
  c->set_name("grass");
  c->set_iou(0.5);
  c->set_gt_pixels(12000);
  return r;
}

TEST(DemoReportTest, WritesPageContactSheetAndChart) {
  testing::ScopedTempDir dir;
  const DemoSequenceResult r = SmallResult();
  ASSERT_TRUE(WriteDemoReport({r}, {{"upload", 1.25}, {"propagate", 2.5}},
                              dir.path(), {.contact_rows = 4})
                  .ok());
  const std::string html = ReadText(dir.path() / "index.html");
  EXPECT_NE(html.find("demo-&lt;seq&gt;"), std::string::npos) << "escaped";
  EXPECT_EQ(html.find("demo-<seq>"), std::string::npos);
  EXPECT_NE(html.find("mIoU 0.750"), std::string::npos);
  EXPECT_NE(html.find("<td>grass</td><td>0.500</td>"), std::string::npos);
  EXPECT_NE(html.find("Keyframes picked by ADS (pick order): 0, 7"),
            std::string::npos);
  EXPECT_NE(html.find("<th>total</th><th>3.75</th>"), std::string::npos);
  // 4 rows: the keyframes 0 and 7, then the evenly spaced 0, 3, 6 (0 is
  // already there).
  EXPECT_NE(html.find("Contact sheet (frames 0, 3, 6, 7)"), std::string::npos)
      << html;
  const cv::Mat sheet =
      cv::imread((dir.path() / "demo-<seq>_contact.png").string());
  ASSERT_FALSE(sheet.empty());
  EXPECT_GE(sheet.cols, 3 * 60);  // frame | ground truth | prediction
  EXPECT_GT(sheet.rows, 4 * 40);  // four rows with their captions
  EXPECT_FALSE(
      cv::imread((dir.path() / "demo-<seq>_iou.png").string()).empty());
}

TEST(DemoReportTest, UniformBaselineBesideThePicks) {
  testing::ScopedTempDir dir;
  DemoSequenceResult r = SmallResult();
  r.uniform_keyframes = {0, 5};
  r.uniform_score.set_miou(0.7);
  r.uniform_score.set_pixel_accuracy(0.9);
  DemoSequenceResult none = SmallResult();
  none.sequence_id = "no-baseline";
  ASSERT_TRUE(WriteDemoReport({r, none}, {}, dir.path()).ok());
  const std::string html = ReadText(dir.path() / "index.html");
  // The summary table: a column for the baseline, with the difference.
  EXPECT_NE(html.find("<th>evenly spaced keyframes</th>"), std::string::npos);
  EXPECT_NE(html.find("<td>mIoU 0.750, pixel accuracy 0.950</td><td>mIoU "
                      "0.700, pixel accuracy 0.900 (picks +0.050)</td>"),
            std::string::npos)
      << html;
  // The section names the evenly spaced frames and both scores.
  EXPECT_NE(html.find("evenly spaced keyframes (frame i&middot;n/K): 0, 5, "
                      "propagated the same way: mIoU 0.700, pixel accuracy "
                      "0.900. The picks score +0.050 against it."),
            std::string::npos)
      << html;
  // A result without a baseline shows none.
  EXPECT_NE(html.find("<td>&ndash;</td>"), std::string::npos);
  EXPECT_EQ(html.find("Baseline"), html.rfind("Baseline"));
}

TEST(DemoReportTest, AnnotationsThatSeededThePicksAreNamed) {
  testing::ScopedTempDir dir;
  DemoSequenceResult fresh = SmallResult();
  DemoSequenceResult seeded = SmallResult();
  seeded.sequence_id = "seeded";
  seeded.earlier_annotations = {2, 4};
  ASSERT_TRUE(WriteDemoReport({fresh, seeded}, {}, dir.path()).ok());
  const std::string html = ReadText(dir.path() / "index.html");
  const size_t note = html.find(
      "<strong>Not a fresh choice:</strong> annotated before this run but "
      "not picked: 2, 4.");
  ASSERT_NE(note, std::string::npos) << html;
  // Only in the seeded sequence's section.
  EXPECT_GT(note, html.find("<h2>seeded</h2>"));
  EXPECT_EQ(html.find("Not a fresh choice"), html.rfind("Not a fresh choice"));
}

TEST(DemoReportTest, JfResultsShowJAndFWithoutChart) {
  testing::ScopedTempDir dir;
  DemoSequenceResult r = SmallResult();
  r.score_is_jf = true;
  r.score.set_j_and_f(0.9);
  r.score.mutable_j()->set_mean(0.88);
  r.score.mutable_f()->set_mean(0.92);
  r.uniform_keyframes = {0, 5};
  r.uniform_score.set_j_and_f(0.93);
  r.uniform_score.mutable_j()->set_mean(0.91);
  r.uniform_score.mutable_f()->set_mean(0.95);
  ASSERT_TRUE(WriteDemoReport({r}, {}, dir.path()).ok());
  const std::string html = ReadText(dir.path() / "index.html");
  EXPECT_NE(html.find("J&amp;F 0.900 (J 0.880, F 0.920)"), std::string::npos);
  // The baseline in the same metric; here the picks lose.
  EXPECT_NE(html.find("J&amp;F 0.930 (J 0.910, F 0.950) (picks -0.030)"),
            std::string::npos)
      << html;
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "demo-<seq>_iou.png"));
}

TEST(DemoReportTest, AttentionFiguresGetTheirSection) {
  testing::ScopedTempDir dir;
  DemoSequenceResult r = SmallResult();
  ASSERT_TRUE(WriteDemoReport({r}, {}, dir.path()).ok());
  EXPECT_EQ(ReadText(dir.path() / "index.html").find("Attention of"),
            std::string::npos)
      << "no section without figures";
  r.attention = DemoAttentionFigures{
      .frame = 7, .model = "dino<s8>", .heatmap_png = "H", .mask_png = "M"};
  ASSERT_TRUE(WriteDemoReport({r}, {}, dir.path()).ok());
  const std::string html = ReadText(dir.path() / "index.html");
  EXPECT_NE(html.find("<h3>Attention of dino&lt;s8&gt;, frame 7</h3>"),
            std::string::npos)
      << html;
  EXPECT_NE(html.find("<img src=\"demo-&lt;seq&gt;_attention.png\""),
            std::string::npos);
  EXPECT_NE(html.find("<img src=\"demo-&lt;seq&gt;_attention_mask.png\""),
            std::string::npos);
  // The received bytes, as they came.
  EXPECT_EQ(ReadText(dir.path() / "demo-<seq>_attention.png"), "H");
  EXPECT_EQ(ReadText(dir.path() / "demo-<seq>_attention_mask.png"), "M");
}

TEST(DemoReportTest, RejectsMismatchedLabels) {
  testing::ScopedTempDir dir;
  DemoSequenceResult r = SmallResult();
  r.predictions.pop_back();
  const absl::Status status = WriteDemoReport({r}, {}, dir.path());
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("10 frames, 10 ground truths and 9"),
            absl::string_view::npos)
      << status;
  r = SmallResult();
  r.ground_truth[3] = cv::Mat(10, 10, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(WriteDemoReport({r}, {}, dir.path()).code(),
            absl::StatusCode::kInvalidArgument);
  r = SmallResult();
  r.ontology = nullptr;
  EXPECT_EQ(WriteDemoReport({r}, {}, dir.path()).code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::client
