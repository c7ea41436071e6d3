#include "core/eval/score.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/data/label_png.h"
#include "core/data/synthetic.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::eval {
namespace {

namespace fs = std::filesystem;

void WriteIds(const fs::path& path, const cv::Mat& ids) {
  fs::create_directories(path.parent_path());
  ASSERT_TRUE(data::WriteIndexedPng(path, ids, {}).ok());
}

TEST(ScoreTest, SegmentationOverFoldersMatchesHandCounts) {
  transeg::testing::ScopedTempDir dir;
  // Two files in nested folders; RELLIS ids 3 (grass), 7 (sky), 0 (void).
  const cv::Mat gt1 = (cv::Mat_<std::uint8_t>(1, 4) << 3, 3, 7, 0);
  const cv::Mat pr1 = (cv::Mat_<std::uint8_t>(1, 4) << 3, 7, 7, 7);
  const cv::Mat gt2 = (cv::Mat_<std::uint8_t>(1, 4) << 7, 7, 7, 7);
  const cv::Mat pr2 = (cv::Mat_<std::uint8_t>(1, 4) << 7, 7, 7, 3);
  WriteIds(dir.path() / "gt/00000/a.png", gt1);
  WriteIds(dir.path() / "gt/00001/b.png", gt2);
  WriteIds(dir.path() / "pred/00000/a.png", pr1);
  WriteIds(dir.path() / "pred/b.png", pr2);  // flat layout also pairs
  ScoreOptions options;
  options.num_threads = 2;
  absl::StatusOr<MiouReport> report =
      ScoreSegmentation(dir.path() / "pred", dir.path() / "gt",
                        data::Ontology::Rellis3d(), options);
  ASSERT_TRUE(report.ok()) << report.status();
  // grass: tp 1, fp 1, fn 1 -> 1/3; sky: tp 4, fp 1, fn 1 -> 4/6.
  EXPECT_EQ(report->files, 2);
  EXPECT_NEAR(report->scores.mean_iou, (1.0 / 3 + 4.0 / 6) / 2, 1e-12);
  EXPECT_NEAR(report->scores.pixel_accuracy, 5.0 / 7, 1e-12);
  const nlohmann::json json = nlohmann::json::parse(ToJson(*report));
  EXPECT_NEAR(json["miou"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(json["per_class"]["grass"].get<double>(), 1.0 / 3, 1e-12);
  EXPECT_FALSE(json["per_class"].contains("tree"));  // absent from both
  EXPECT_EQ(json["present"].size(), 2u);
  const std::string table = FormatTable(*report);
  EXPECT_NE(table.find("grass"), std::string::npos);
  EXPECT_NE(table.find("absent from GT and prediction (left out of the mean): "
                       "dirt, tree"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("mIoU 50.00 over 2 present class(es)"),
            std::string::npos)
      << table;
}

TEST(ScoreTest, MissingPredictionIsNamed) {
  transeg::testing::ScopedTempDir dir;
  WriteIds(dir.path() / "gt/x.png", cv::Mat(2, 2, CV_8UC1, cv::Scalar(3)));
  fs::create_directories(dir.path() / "pred");
  absl::StatusOr<MiouReport> report = ScoreSegmentation(
      dir.path() / "pred", dir.path() / "gt", data::Ontology::Rellis3d());
  EXPECT_EQ(report.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(std::string(report.status().message()).find("x.png"),
            std::string::npos);
  EXPECT_EQ(ScoreSegmentation(dir.path() / "nope", dir.path() / "gt",
                              data::Ontology::Rellis3d())
                .status()
                .code(),
            absl::StatusCode::kNotFound);
}

TEST(ScoreTest, RealRellisLabelAgainstItselfIsPerfect) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const fs::path gt = data / "rellis3d/00000/pylon_camera_node_label_id";
  // Scoring the label against a half-resolution copy of itself exercises the
  // nearest resize on real data: the score is high but not perfect.
  transeg::testing::ScopedTempDir dir;
  const cv::Mat ids = cv::imread(
      (gt / "frame000104-1581624663_149.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(ids.empty());
  cv::Mat half;
  cv::resize(ids, half, ids.size() / 2, 0, 0, cv::INTER_NEAREST);
  WriteIds(dir.path() / "frame000104-1581624663_149.png", half);
  absl::StatusOr<MiouReport> self =
      ScoreSegmentation(gt, gt, data::Ontology::Rellis3d());
  ASSERT_TRUE(self.ok()) << self.status();
  EXPECT_EQ(self->scores.mean_iou, 1.0);
  EXPECT_EQ(self->scores.present_ids,
            (std::vector<int>{3, 4, 7, 8, 9, 17, 18, 19, 31, 33}));
  absl::StatusOr<MiouReport> resized =
      ScoreSegmentation(dir.path(), gt, data::Ontology::Rellis3d());
  ASSERT_TRUE(resized.ok()) << resized.status();
  EXPECT_GT(resized->scores.pixel_accuracy, 0.98);
  EXPECT_LT(resized->scores.pixel_accuracy, 1.0);
}

// Independent J and F for one frame, written from the definitions with other
// primitives than core/eval: masks from OpenCV's own decoders, boundaries by
// whole-image shifts, and the tolerance test by an exact Euclidean distance
// transform instead of a dilation.
cv::Mat ShiftedLeftUp(const cv::Mat& m, int dx, int dy) {
  cv::Mat out(m.size(), CV_8UC1, cv::Scalar(0));
  m(cv::Rect(dx, dy, m.cols - dx, m.rows - dy))
      .copyTo(out(cv::Rect(0, 0, m.cols - dx, m.rows - dy)));
  return out;
}

cv::Mat Boundary(const cv::Mat& mask01) {
  const cv::Mat e = ShiftedLeftUp(mask01, 1, 0),
                s = ShiftedLeftUp(mask01, 0, 1),
                se = ShiftedLeftUp(mask01, 1, 1);
  cv::Mat b = (mask01 ^ e) | (mask01 ^ s) | (mask01 ^ se);
  const int h = mask01.rows, w = mask01.cols;
  cv::Mat last_row = mask01.row(h - 1) ^ e.row(h - 1);
  last_row.copyTo(b.row(h - 1));
  cv::Mat last_col = mask01.col(w - 1) ^ s.col(w - 1);
  last_col.copyTo(b.col(w - 1));
  b.at<std::uint8_t>(h - 1, w - 1) = 0;
  return b;
}

double IndependentF(const cv::Mat& gt01, const cv::Mat& pred01) {
  const cv::Mat bg = Boundary(gt01), bp = Boundary(pred01);
  const int ng = cv::countNonZero(bg), np = cv::countNonZero(bp);
  if (ng == 0 && np == 0) return 1;
  if (ng == 0 || np == 0) return 0;
  const double r = std::ceil(0.008 * std::hypot(gt01.cols, gt01.rows));
  auto matched = [r](const cv::Mat& from, const cv::Mat& to) {
    cv::Mat dist;
    cv::distanceTransform(to == 0, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    // Squared distances are integers, so <= r + 1e-3 is exactly <= r.
    return cv::countNonZero((dist <= r + 1e-3) & (from != 0));
  };
  const double precision = static_cast<double>(matched(bp, bg)) / np;
  const double recall = static_cast<double>(matched(bg, bp)) / ng;
  if (precision + recall == 0) return 0;
  return 2 * precision * recall / (precision + recall);
}

TEST(ScoreTest, OsvosOnDavis2016MatchesIndependentComputation) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const fs::path gt_root = data / "davis2016/Annotations/480p";
  const fs::path pred_root = data / "davis2016/osvos-results";
  absl::StatusOr<JfReport> report = ScoreVideoObjects(pred_root, gt_root);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->sequences, 3);
  ASSERT_EQ(report->objects.size(), 3u);
  const std::map<std::string, size_t> frames = {
      {"blackswan", 50}, {"car-shadow", 40}, {"cows", 104}};
  double jf_sum = 0;
  for (const ObjectResult& object : report->objects) {
    const std::string seq = object.name.substr(0, object.name.size() - 2);
    ASSERT_TRUE(frames.count(seq)) << object.name;
    const size_t n = frames.at(seq);
    ASSERT_EQ(object.j.size(), n - 2) << seq;  // first and last dropped
    double j_sum = 0, f_sum = 0;
    for (size_t i = 1; i + 1 < n; ++i) {
      char name[32];
      std::snprintf(name, sizeof(name), "%05zu.png", i);
      const cv::Mat gt = cv::imread((gt_root / seq / name).string(),
                                    cv::IMREAD_GRAYSCALE) > 127;
      // OSVOS files are palette PNGs; imread expands them to colour and the
      // object is every non-black pixel.
      cv::Mat pred_bgr = cv::imread((pred_root / seq / name).string());
      ASSERT_FALSE(gt.empty());
      ASSERT_FALSE(pred_bgr.empty());
      cv::Mat pred_grey;
      cv::cvtColor(pred_bgr, pred_grey, cv::COLOR_BGR2GRAY);
      const cv::Mat pred = pred_grey > 0;
      const int inter = cv::countNonZero(gt & pred);
      const int uni = cv::countNonZero(gt | pred);
      const double j = uni == 0 ? 1.0 : static_cast<double>(inter) / uni;
      const double f = IndependentF(gt / 255, pred / 255);
      EXPECT_NEAR(object.j[i - 1], j, 1e-12) << seq << " " << name;
      EXPECT_NEAR(object.f[i - 1], f, 1e-12) << seq << " " << name;
      j_sum += j;
      f_sum += f;
    }
    const double j_mean = j_sum / (n - 2), f_mean = f_sum / (n - 2);
    EXPECT_NEAR(object.j_stats.mean, j_mean, 1e-12) << seq;
    EXPECT_NEAR(object.f_stats.mean, f_mean, 1e-12) << seq;
    // A published method on easy sequences: sanity bounds, not a target.
    EXPECT_GT(j_mean, 0.5) << seq;
    EXPECT_GT(f_mean, 0.5) << seq;
    jf_sum += (j_mean + f_mean) / 2;
  }
  EXPECT_NEAR(report->summary.j_and_f, jf_sum / 3, 1e-12);
  const nlohmann::json json = nlohmann::json::parse(ToJson(*report));
  EXPECT_NEAR(json["J&F"].get<double>(), report->summary.j_and_f, 1e-12);
  EXPECT_EQ(json["per_object"].size(), 3u);
  EXPECT_TRUE(json["J"].contains("decay"));
  EXPECT_NE(FormatTable(*report).find("blackswan_1"), std::string::npos);
}

TEST(ScoreTest, VideoScoringNeedsNoFirstOrLastPrediction) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  transeg::testing::ScopedTempDir dir;
  const fs::path gt = data / "davis2016/Annotations/480p/car-shadow";
  const fs::path pred = dir.path() / "car-shadow";
  fs::create_directories(pred);
  for (int i = 1; i <= 38; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%05d.png", i);
    fs::copy_file(data / "davis2016/osvos-results/car-shadow" / name,
                  pred / name);
  }
  absl::StatusOr<JfReport> report = ScoreVideoObjects(pred, gt);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->objects.size(), 1u);
  EXPECT_EQ(report->objects[0].name, "car-shadow_1");
  EXPECT_EQ(report->objects[0].j.size(), 38u);
  // A trailing slash names the same sequence.
  absl::StatusOr<JfReport> slash =
      ScoreVideoObjects(pred, fs::path(gt.string() + "/"));
  ASSERT_TRUE(slash.ok()) << slash.status();
  EXPECT_EQ(slash->objects[0].name, "car-shadow_1");
  fs::remove(pred / "00020.png");
  EXPECT_EQ(ScoreVideoObjects(pred, gt).status().code(),
            absl::StatusCode::kNotFound);
}

TEST(ScoreTest, ThreadCountDoesNotChangeTheMatrix) {
  // Synthetic GT against the labels of a neighbouring frame, over 12 files.
  transeg::testing::ScopedTempDir dir;
  data::SyntheticOptions options;
  options.num_frames = 14;
  options.width = 96;
  options.height = 64;
  absl::StatusOr<data::SyntheticSequence> seq =
      data::SyntheticSequence::Create(options);
  ASSERT_TRUE(seq.ok());
  for (int i = 0; i < 12; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%05d.png", i);
    WriteIds(dir.path() / "gt" / name, seq->Frame(i)->labels);
    WriteIds(dir.path() / "pred" / name, seq->Frame(i + 2)->labels);
  }
  ScoreOptions one, many;
  one.num_threads = 1;
  many.num_threads = 5;
  absl::StatusOr<MiouReport> a = ScoreSegmentation(
      dir.path() / "pred", dir.path() / "gt", data::Ontology::Rellis3d(), one);
  absl::StatusOr<MiouReport> b = ScoreSegmentation(
      dir.path() / "pred", dir.path() / "gt", data::Ontology::Rellis3d(), many);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_EQ(a->scores.classes.size(), b->scores.classes.size());
  for (size_t i = 0; i < a->scores.classes.size(); ++i) {
    EXPECT_EQ(a->scores.classes[i].tp, b->scores.classes[i].tp);
    EXPECT_EQ(a->scores.classes[i].fp, b->scores.classes[i].fp);
    EXPECT_EQ(a->scores.classes[i].fn, b->scores.classes[i].fn);
  }
  EXPECT_EQ(a->scores.valid_pixels, 12 * 96 * 64);  // the generator has no void
  EXPECT_GT(a->scores.mean_iou, 0.0);
  EXPECT_LT(a->scores.mean_iou, 1.0);
}

TEST(ScoreTest, RugdColourLabelsScoreAgainstIdPredictions) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  // The colour-coded GT against its own ids written as a grey PNG: perfect,
  // and void (8 px in village_00003) stays out of the counts.
  transeg::testing::ScopedTempDir dir;
  const fs::path gt = data / "rugd/RUGD_annotations";
  std::int64_t void_pixels = 0;
  for (const char* seq :
       {"creek", "park-1", "park-2", "trail-3", "trail-7", "village"}) {
    for (const fs::directory_entry& e : fs::directory_iterator(gt / seq)) {
      absl::StatusOr<cv::Mat> ids =
          data::ReadLabelMap(e.path(), data::Ontology::Rugd());
      ASSERT_TRUE(ids.ok()) << ids.status();
      void_pixels += cv::countNonZero(*ids == 0);
      WriteIds(dir.path() / seq / e.path().filename(), *ids);
    }
  }
  absl::StatusOr<MiouReport> report =
      ScoreSegmentation(dir.path(), gt, data::Ontology::Rugd());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->files, 6);
  EXPECT_EQ(report->scores.mean_iou, 1.0);
  EXPECT_EQ(report->scores.pixel_accuracy, 1.0);
  EXPECT_GE(void_pixels, 8);  // village_00003 alone has 8
  EXPECT_EQ(report->scores.valid_pixels, 6 * 688 * 550 - void_pixels);
}

TEST(ScoreTest, Davis2017IndexedMultiObjectSequence) {
  // Two objects in palette PNGs (void 255 in the GT); the prediction is
  // right on frame 1 and drops object 2 on frame 2; frames 0 and 3 are not
  // scored.
  transeg::testing::ScopedTempDir dir;
  const cv::Size size(64, 48);
  auto frame = [&](bool with_second) {
    cv::Mat ids(size, CV_8UC1, cv::Scalar(0));
    ids(cv::Rect(4, 4, 20, 20)).setTo(1);
    if (with_second) ids(cv::Rect(36, 20, 16, 16)).setTo(2);
    ids(cv::Rect(0, 40, 8, 8)).setTo(255);  // void in the GT
    return ids;
  };
  for (int i = 0; i < 4; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%05d.png", i);
    fs::create_directories(dir.path() / "gt/seq");
    fs::create_directories(dir.path() / "pred/seq");
    ASSERT_TRUE(data::WriteIndexedPng(dir.path() / "gt/seq" / name, frame(true),
                                      data::DavisPalette())
                    .ok());
    cv::Mat pred = frame(i != 2);
    pred.setTo(0, pred == 255);
    ASSERT_TRUE(data::WriteIndexedPng(dir.path() / "pred/seq" / name, pred,
                                      data::DavisPalette())
                    .ok());
  }
  absl::StatusOr<JfReport> report =
      ScoreVideoObjects(dir.path() / "pred", dir.path() / "gt");
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->objects.size(), 2u);
  EXPECT_EQ(report->objects[0].name, "seq_1");
  EXPECT_EQ(report->objects[0].j, (std::vector<double>{1.0, 1.0}));
  EXPECT_EQ(report->objects[1].j, (std::vector<double>{1.0, 0.0}));
  EXPECT_EQ(report->objects[1].f, (std::vector<double>{1.0, 0.0}));
  EXPECT_NEAR(report->summary.j.mean, 0.75, 1e-12);
  EXPECT_NEAR(report->summary.j_and_f, 0.75, 1e-12);
}

}  // namespace
}  // namespace transeg::eval
