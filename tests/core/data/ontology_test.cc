#include "core/data/ontology.h"

#include <set>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::data {
namespace {

TEST(OntologyTest, DecodeLabelMapReadsBytesAndRejectsUnknownIds) {
  cv::Mat ids(4, 6, CV_8UC1, cv::Scalar(3));  // grass
  ids.at<std::uint8_t>(1, 2) = 7;             // sky
  std::vector<uchar> png;
  cv::imencode(".png", ids, png);
  const std::string bytes(png.begin(), png.end());
  absl::StatusOr<cv::Mat> decoded = DecodeLabelMap(bytes, Ontology::Rellis3d());
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(cv::countNonZero(*decoded != ids), 0);

  ids.at<std::uint8_t>(0, 0) = 2;  // no RELLIS-3D class has id 2
  cv::imencode(".png", ids, png);
  absl::StatusOr<cv::Mat> bad =
      DecodeLabelMap(std::string(png.begin(), png.end()), Ontology::Rellis3d());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("id 2"), absl::string_view::npos);
  EXPECT_EQ(DecodeLabelMap("not a png", Ontology::Rellis3d()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(OntologyTest, BuiltInsHaveTheDocumentedSizes) {
  EXPECT_EQ(Ontology::Rellis3d().classes().size(), 20u);
  EXPECT_EQ(Ontology::Rellis3dTrain().classes().size(), 19u);
  EXPECT_EQ(Ontology::Rugd().classes().size(), 25u);
  EXPECT_EQ(Ontology::Davis().classes().size(), 256u);
  EXPECT_TRUE(Ontology::Rellis3d().IsIgnored(0));
  EXPECT_FALSE(Ontology::Rellis3d().IsIgnored(1));
  EXPECT_TRUE(Ontology::Davis().IsIgnored(255));
  EXPECT_EQ(Ontology::Rellis3d().Find(31)->name, "puddle");
  EXPECT_EQ(Ontology::Rellis3d().Find(2), nullptr);
  EXPECT_EQ(Ontology::Rugd().Find(23)->colour, (Rgb{101, 101, 11}));
  EXPECT_EQ(Ontology::Rellis3dTrain().Find(18)->name, "rubble");
  EXPECT_EQ(Ontology::Rellis3dTrain().Find(5)->name, "sky");
}

TEST(OntologyTest, RellisTrainMappingIsTheOfficialOne) {
  const IdMapping& m = Rellis3dRawToTrain();
  EXPECT_EQ(m[0], 0);
  EXPECT_EQ(m[1], 0);
  EXPECT_EQ(m[3], 1);
  EXPECT_EQ(m[12], 9);
  EXPECT_EQ(m[34], 18);
  EXPECT_EQ(m[29], 1);
  EXPECT_EQ(m[30], 1);
  EXPECT_EQ(m[32], 4);
  EXPECT_EQ(m[2], -1);
  // Every raw class except void/dirt lands on a distinct train id whose
  // name is the raw class's name.
  std::set<int> train_ids;
  for (const ClassInfo& c : Ontology::Rellis3d().classes()) {
    if (c.id <= 1) continue;
    EXPECT_TRUE(train_ids.insert(m[c.id]).second) << c.name;
    EXPECT_EQ(Ontology::Rellis3dTrain().Find(m[c.id])->name, c.name);
  }
  cv::Mat raw = (cv::Mat_<std::uint8_t>(1, 3) << 1, 33, 30);
  absl::StatusOr<cv::Mat> train = MapIds(raw, m);
  ASSERT_TRUE(train.ok());
  EXPECT_EQ(train->at<std::uint8_t>(0, 0), 0);
  EXPECT_EQ(train->at<std::uint8_t>(0, 1), 17);
  EXPECT_EQ(train->at<std::uint8_t>(0, 2), 1);
  raw.at<std::uint8_t>(0, 1) = 2;
  EXPECT_EQ(MapIds(raw, m).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(OntologyTest, ColourRoundTripAndUnknownColourIsAnError) {
  const Ontology& rugd = Ontology::Rugd();
  cv::Mat ids = (cv::Mat_<std::uint8_t>(2, 3) << 0, 3, 7, 24, 21, 3);
  absl::StatusOr<cv::Mat> rgb = rugd.IdsToColours(ids);
  ASSERT_TRUE(rgb.ok());
  EXPECT_EQ(rgb->at<cv::Vec3b>(0, 2), cv::Vec3b(0, 0, 255));  // sky, RGB order
  absl::StatusOr<cv::Mat> back = rugd.ColoursToIds(*rgb);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(cv::norm(*back, ids, cv::NORM_INF), 0.0);
  rgb->at<cv::Vec3b>(1, 1) = cv::Vec3b(1, 2, 3);
  absl::StatusOr<cv::Mat> bad = rugd.ColoursToIds(*rgb);
  ASSERT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(bad.status().message()).find("(1,2,3) at pixel (1,1)"),
            std::string::npos)
      << bad.status();
  ids.at<std::uint8_t>(0, 0) = 200;
  EXPECT_EQ(rugd.IdsToColours(ids).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(OntologyTest, JsonRoundTripAndValidation) {
  absl::StatusOr<Ontology> parsed = Ontology::FromJson(R"({
    "name": "farm",
    "classes": [{"id": 0, "name": "void", "color": [0, 0, 0]},
                {"id": 5, "name": "crop", "color": [0, 200, 0]}],
    "ignore": [0]})");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->name(), "farm");
  EXPECT_EQ(parsed->max_id(), 5);
  EXPECT_TRUE(parsed->IsIgnored(0));
  absl::StatusOr<Ontology> again = Ontology::FromJson(parsed->ToJson());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->ToJson(), parsed->ToJson());
  absl::StatusOr<Ontology> rellis =
      Ontology::FromJson(Ontology::Rellis3d().ToJson());
  ASSERT_TRUE(rellis.ok());
  EXPECT_EQ(rellis->classes().size(), 20u);

  const char* bad[] = {
      "{",
      R"({"classes": []})",
      R"({"classes": [{"id": 300, "name": "x", "color": [0,0,0]}]})",
      R"({"classes": [{"id": 1, "name": "x", "color": [0,0,0]},
                      {"id": 1, "name": "y", "color": [1,0,0]}]})",
      R"({"classes": [{"id": 1, "name": "x", "color": [0,0,0]},
                      {"id": 2, "name": "x", "color": [1,0,0]}]})",
      R"({"classes": [{"id": 1, "name": "x", "color": [0,0,0]},
                      {"id": 2, "name": "y", "color": [0,0,0]}]})",
      R"({"classes": [{"id": 1, "name": "x", "color": [0,0,999]}]})",
      R"({"classes": [{"id": 1, "name": "x", "color": [0,0,0]}], "ignore": [4]})",
      R"({"classes": [{"id": 1, "name": "x"}]})",
  };
  for (const char* json : bad) {
    EXPECT_EQ(Ontology::FromJson(json).status().code(),
              absl::StatusCode::kInvalidArgument)
        << json;
  }
}

TEST(OntologyTest, ReadsRealRellisIdsAndRugdColours) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<cv::Mat> rellis =
      ReadLabelMap(data /
                       "rellis3d/00000/pylon_camera_node_label_id/"
                       "frame000104-1581624663_149.png",
                   Ontology::Rellis3d());
  ASSERT_TRUE(rellis.ok()) << rellis.status();
  EXPECT_EQ(rellis->size(), cv::Size(1920, 1200));
  std::set<int> present;
  for (int i = 0; i < rellis->rows * rellis->cols; ++i) {
    present.insert(rellis->data[i]);
  }
  EXPECT_EQ(present, (std::set<int>{3, 4, 7, 8, 9, 17, 18, 19, 31, 33}));

  absl::StatusOr<cv::Mat> rugd =
      ReadLabelMap(data / "rugd/RUGD_annotations/village/village_00003.png",
                   Ontology::Rugd());
  ASSERT_TRUE(rugd.ok()) << rugd.status();
  EXPECT_EQ(rugd->size(), cv::Size(688, 550));
  // The research notes counted 8 void pixels in this frame.
  EXPECT_EQ(cv::countNonZero(*rugd == 0), 8);
  // The same file read against RELLIS fails on a RUGD-only colour.
  EXPECT_EQ(
      ReadLabelMap(data / "rugd/RUGD_annotations/village/village_00003.png",
                   Ontology::Rellis3d())
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(OntologyTest, Davis2016BinaryMaskReadsAsOneObject) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<cv::Mat> mask =
      ReadLabelMap(data / "davis2016/Annotations/480p/blackswan/00000.png",
                   Ontology::Davis());
  ASSERT_TRUE(mask.ok()) << mask.status();
  double hi = 0;
  cv::minMaxLoc(*mask, nullptr, &hi);
  EXPECT_EQ(hi, 1);
  EXPECT_GT(cv::countNonZero(*mask), 1000);
  LabelReadOptions raw;
  raw.binary_255_is_object = false;
  absl::StatusOr<cv::Mat> as_void =
      ReadLabelMap(data / "davis2016/Annotations/480p/blackswan/00000.png",
                   Ontology::Davis(), raw);
  ASSERT_TRUE(as_void.ok());
  cv::minMaxLoc(*as_void, nullptr, &hi);
  EXPECT_EQ(hi, 255);
}

TEST(OntologyTest, PaletteLabelsUseIndicesUnlessTheColoursSayOtherwise) {
  transeg::testing::ScopedTempDir dir;
  const cv::Mat ids = (cv::Mat_<std::uint8_t>(1, 3) << 0, 1, 2);
  // Indices with the ontology's own palette: read as ids.
  ASSERT_TRUE(
      WriteIndexedPng(dir.path() / "own.png", ids, Ontology::Rugd().Palette())
          .ok());
  absl::StatusOr<cv::Mat> own =
      ReadLabelMap(dir.path() / "own.png", Ontology::Rugd());
  ASSERT_TRUE(own.ok()) << own.status();
  EXPECT_EQ(cv::norm(*own, ids, cv::NORM_INF), 0.0);
  // A colour-coded label saved with an arbitrary palette order: index 0 is
  // sky, 1 grass, 2 void; the colours decide.
  const std::vector<Rgb> shuffled = {{0, 0, 255}, {0, 102, 0}, {0, 0, 0}};
  ASSERT_TRUE(WriteIndexedPng(dir.path() / "colour.png", ids, shuffled).ok());
  absl::StatusOr<cv::Mat> colour =
      ReadLabelMap(dir.path() / "colour.png", Ontology::Rugd());
  ASSERT_TRUE(colour.ok()) << colour.status();
  EXPECT_EQ(colour->at<std::uint8_t>(0, 0), 7);
  EXPECT_EQ(colour->at<std::uint8_t>(0, 1), 3);
  EXPECT_EQ(colour->at<std::uint8_t>(0, 2), 0);
  // A palette of unrelated colours (the DAVIS palette under RUGD): indices.
  ASSERT_TRUE(
      WriteIndexedPng(dir.path() / "davis.png", ids, DavisPalette()).ok());
  absl::StatusOr<cv::Mat> davis =
      ReadLabelMap(dir.path() / "davis.png", Ontology::Rugd());
  ASSERT_TRUE(davis.ok()) << davis.status();
  EXPECT_EQ(cv::norm(*davis, ids, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace transeg::data
