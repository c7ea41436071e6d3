#include "core/eval/pictures.h"

#include <fstream>
#include <sstream>
#include <string>

#include "core/data/synthetic.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::eval {
namespace {

int CountColour(const cv::Mat& bgr, const cv::Vec3b& colour) {
  int n = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    for (int x = 0; x < bgr.cols; ++x) n += bgr.at<cv::Vec3b>(y, x) == colour;
  }
  return n;
}

TEST(PicturesTest, OverlayBlendsClassColoursAndSkipsVoid) {
  const data::Ontology& rellis = data::Ontology::Rellis3d();
  const cv::Mat frame(2, 2, CV_8UC3, cv::Scalar(100, 100, 100));
  const cv::Mat ids = (cv::Mat_<std::uint8_t>(2, 2) << 7, 7, 0, 3);
  absl::StatusOr<cv::Mat> full = ColourOverlay(frame, ids, rellis, 1.0);
  ASSERT_TRUE(full.ok()) << full.status();
  EXPECT_EQ(full->at<cv::Vec3b>(0, 0), cv::Vec3b(255, 0, 0));      // sky, BGR
  EXPECT_EQ(full->at<cv::Vec3b>(1, 0), cv::Vec3b(100, 100, 100));  // void
  absl::StatusOr<cv::Mat> half = ColourOverlay(frame, ids, rellis, 0.5);
  ASSERT_TRUE(half.ok());
  EXPECT_EQ(half->at<cv::Vec3b>(1, 1),
            cv::Vec3b(50, 101, 50));  // grass 0,102,0
  absl::StatusOr<cv::Mat> none = ColourOverlay(frame, ids, rellis, 0.0);
  EXPECT_EQ(cv::norm(*none, frame, cv::NORM_INF), 0.0);
  EXPECT_EQ(ColourOverlay(frame, ids, rellis, 1.5).status().code(),
            absl::StatusCode::kInvalidArgument);
  const cv::Mat bad = (cv::Mat_<std::uint8_t>(2, 2) << 2, 2, 2, 2);
  EXPECT_EQ(ColourOverlay(frame, bad, rellis).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PicturesTest, SideBySideHasThreePanelsAndALegendOfPresentClasses) {
  data::SyntheticOptions options;
  options.num_frames = 2;
  options.width = 160;
  options.height = 100;
  absl::StatusOr<data::SyntheticSequence> seq =
      data::SyntheticSequence::Create(options);
  ASSERT_TRUE(seq.ok());
  const data::SyntheticFrame f = *seq->Frame(1);
  cv::Mat pred = f.labels.clone();
  pred(cv::Rect(0, 0, 20, 20)).setTo(17);  // a person the GT lacks
  absl::StatusOr<cv::Mat> strip =
      SideBySide(f.image, f.labels, pred, data::Ontology::Rellis3d());
  ASSERT_TRUE(strip.ok()) << strip.status();
  EXPECT_EQ(strip->cols, 3 * 160 + 4 * 6);
  EXPECT_GT(strip->rows, 100);
  // The first panel is the frame itself.
  EXPECT_EQ(
      cv::norm((*strip)(cv::Rect(6, 22, 160, 100)), f.image, cv::NORM_INF),
      0.0);
  // The legend holds a 12x12 swatch interior in the person colour
  // (204,153,255 RGB) although only the prediction has it.
  const cv::Mat legend =
      (*strip)(cv::Rect(0, 22 + 100, strip->cols, strip->rows - 122));
  EXPECT_GE(CountColour(legend, cv::Vec3b(255, 153, 204)), 144);
  // Absent classes get no swatch: no building red (255,0,0 RGB).
  EXPECT_EQ(CountColour(legend, cv::Vec3b(0, 0, 255)), 0);
}

MiouReport ToyReport() {
  ConfusionMatrix matrix(35, {0});
  const cv::Mat gt = (cv::Mat_<std::uint8_t>(1, 4) << 3, 3, 7, 7);
  const cv::Mat pr = (cv::Mat_<std::uint8_t>(1, 4) << 3, 7, 7, 7);
  EXPECT_TRUE(matrix.Add(gt, pr).ok());
  return MiouReport{data::Ontology::Rellis3d(), 1, ComputeScores(matrix)};
}

TEST(PicturesTest, BarChartPngBarLengthsFollowIou) {
  const cv::Mat chart = IouBarChart(ToyReport());
  // grass IoU 1/2 -> 200 px of (0,102,0); sky IoU 2/3 -> 267 px of blue, per
  // bar row of 16 px.
  EXPECT_EQ(CountColour(chart, cv::Vec3b(0, 102, 0)), 200 * 16);
  EXPECT_EQ(CountColour(chart, cv::Vec3b(255, 0, 0)), 267 * 16);
}

TEST(PicturesTest, BarChartSvgNamesClassesAndEscapes) {
  const std::string svg = IouBarChartSvg(ToyReport());
  EXPECT_NE(svg.find(">grass</text>"), std::string::npos);
  EXPECT_NE(svg.find(">66.7</text>"), std::string::npos);
  EXPECT_NE(svg.find("fill=\"rgb(0,0,255)\""), std::string::npos);
  EXPECT_EQ(svg.find(">tree</text>"), std::string::npos);  // absent
  absl::StatusOr<data::Ontology> odd = data::Ontology::FromJson(
      R"({"name": "a<b", "classes": [{"id": 0, "name": "x&y", "color": [1,2,3]}]})");
  ASSERT_TRUE(odd.ok());
  ConfusionMatrix matrix(1, {});
  ASSERT_TRUE(matrix
                  .Add(cv::Mat(1, 1, CV_8UC1, cv::Scalar(0)),
                       cv::Mat(1, 1, CV_8UC1, cv::Scalar(0)))
                  .ok());
  const std::string escaped =
      IouBarChartSvg(MiouReport{*odd, 1, ComputeScores(matrix)});
  EXPECT_NE(escaped.find("x&amp;y"), std::string::npos);
  EXPECT_NE(escaped.find("a&lt;b"), std::string::npos);
}

TEST(PicturesTest, WritesChartByExtension) {
  transeg::testing::ScopedTempDir dir;
  ASSERT_TRUE(WriteIouBarChart(ToyReport(), dir.path() / "iou.png").ok());
  ASSERT_TRUE(WriteIouBarChart(ToyReport(), dir.path() / "iou.svg").ok());
  EXPECT_FALSE(cv::imread((dir.path() / "iou.png").string()).empty());
  std::ifstream svg(dir.path() / "iou.svg");
  std::stringstream text;
  text << svg.rdbuf();
  EXPECT_EQ(text.str(), IouBarChartSvg(ToyReport()));
  EXPECT_EQ(WriteIouBarChart(ToyReport(), dir.path() / "iou.jpg").code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(XmlEscapeTest, EscapesMarkupAndQuotes) {
  EXPECT_EQ(XmlEscape(R"(a<b & "c">)"), "a&lt;b &amp; &quot;c&quot;&gt;");
  EXPECT_EQ(XmlEscape("plain"), "plain");
}

}  // namespace
}  // namespace transeg::eval
