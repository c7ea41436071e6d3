// The annotation-tool layouts: CVAT labelmap.txt written and parsed, stems,
// colour masks mapped to ids (unknown colours named with file, colour and
// first pixel), and CVAT exports listed from a folder or a ZIP archive.
#include "client/io/annotation_formats.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/io/file_tree.h"
#include "core/io/file.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// An RGB image (R,G,B order) encoded as an RGB PNG.
std::string RgbPng(const cv::Mat& rgb) {
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<uchar> out;
  EXPECT_TRUE(cv::imencode(".png", bgr, out));
  return std::string(out.begin(), out.end());
}

TEST(MaskFormatTest, ParsesTheThreeNames) {
  EXPECT_EQ(*ParseMaskFormat(""), MaskFormat::kIds);
  EXPECT_EQ(*ParseMaskFormat("ids"), MaskFormat::kIds);
  EXPECT_EQ(*ParseMaskFormat("cvat-mask"), MaskFormat::kCvatMask);
  EXPECT_EQ(*ParseMaskFormat("colour"), MaskFormat::kColour);
  const auto bad = ParseMaskFormat("coco");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("'coco'"));
}

TEST(CvatLabelmapTest, RugdPutsVoidFirstAsBackground) {
  const data::Ontology& rugd = data::Ontology::Rugd();
  const auto text = FormatCvatLabelmap(rugd);
  ASSERT_TRUE(text.ok()) << text.status();
  const std::vector<std::string> lines = absl::StrSplit(*text, '\n');
  ASSERT_EQ(lines.size(), rugd.classes().size() + 2);  // Header, last "".
  EXPECT_EQ(lines[0], "# label:color_rgb:parts:actions");
  EXPECT_EQ(lines[1], "background:0,0,0::");
  EXPECT_EQ(lines[2], "dirt:108,64,20::");
  EXPECT_EQ(lines[10], "container/generic-object:255,0,127::");
  EXPECT_EQ(lines[25], "picnic-table:114,85,47::");
  EXPECT_EQ(lines[26], "");
}

TEST(CvatLabelmapTest, DavisBackgroundKeepsItsPlaceAndVoidIsAClass) {
  const auto text = FormatCvatLabelmap(data::Ontology::Davis());
  ASSERT_TRUE(text.ok());
  EXPECT_THAT(*text, HasSubstr("\nbackground:0,0,0::\n"));
  const auto entries = ParseCvatLabelmap(*text);
  ASSERT_TRUE(entries.ok());
  ASSERT_EQ(entries->size(), 256u);
  EXPECT_EQ(entries->back().name, "void");
}

TEST(CvatLabelmapTest, WriteThenParseThenBindGivesTheOntologyBack) {
  for (const char* name : {"rugd", "rellis", "rellis-train", "davis"}) {
    SCOPED_TRACE(name);
    const data::Ontology& ontology = *data::Ontology::FindBuiltin(name);
    const auto entries = ParseCvatLabelmap(*FormatCvatLabelmap(ontology));
    ASSERT_TRUE(entries.ok()) << entries.status();
    const auto bound = BindLabelmap(*entries, ontology, "labelmap.txt");
    ASSERT_TRUE(bound.ok()) << bound.status();
    ASSERT_EQ(bound->classes().size(), ontology.classes().size());
    for (size_t k = 0; k < ontology.classes().size(); ++k) {
      EXPECT_EQ(bound->classes()[k].id, ontology.classes()[k].id);
      EXPECT_EQ(bound->classes()[k].name, ontology.classes()[k].name);
      EXPECT_EQ(bound->classes()[k].colour, ontology.classes()[k].colour);
      EXPECT_EQ(bound->IsIgnored(bound->classes()[k].id),
                ontology.IsIgnored(ontology.classes()[k].id));
    }
  }
}

TEST(CvatLabelmapTest, ParsesWhatCvatWritesAndRefusesMalformedLines) {
  // CVAT's own export: parts and actions empty, CRLF, colours recoloured.
  const auto entries = ParseCvatLabelmap(
      "# label:color_rgb:parts:actions\r\nbackground:0,0,0::\r\n"
      "grass: 10, 20, 30::\r\n\r\ntree:1,2,3:trunk:\r\n");
  ASSERT_TRUE(entries.ok()) << entries.status();
  ASSERT_EQ(entries->size(), 3u);
  EXPECT_EQ((*entries)[1].name, "grass");
  EXPECT_EQ((*entries)[1].colour, (data::Rgb{10, 20, 30}));
  EXPECT_EQ((*entries)[2].colour, (data::Rgb{1, 2, 3}));

  for (const char* bad :
       {"grass\n", "grass:1,2\n", "grass:1,2,256::\n", ":1,2,3::\n",
        "grass:a,b,c::\n", "grass:-1,2,3::\n"}) {
    const auto parsed = ParseCvatLabelmap(absl::StrCat("# h\n", bad));
    ASSERT_FALSE(parsed.ok()) << bad;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(parsed.status().message(), HasSubstr("line 2"));
  }
  const auto twice = ParseCvatLabelmap("a:1,1,1::\na:2,2,2::\n");
  ASSERT_FALSE(twice.ok());
  EXPECT_THAT(twice.status().message(), HasSubstr("repeats 'a'"));
}

TEST(CvatLabelmapTest, BindRefusesUnknownNamesAndSharedColours) {
  const data::Ontology& rugd = data::Ontology::Rugd();
  const auto unknown =
      BindLabelmap({{"grass", {0, 102, 0}}, {"lava", {9, 9, 9}}}, rugd, "L");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown.status().message(), HasSubstr("'lava'"));
  const auto shared =
      BindLabelmap({{"grass", {1, 1, 1}}, {"tree", {1, 1, 1}}}, rugd, "L");
  ASSERT_FALSE(shared.ok());
  EXPECT_THAT(shared.status().message(), HasSubstr("(1,1,1)"));
  // "background" and the black class's own name are one class.
  EXPECT_FALSE(
      BindLabelmap({{"background", {0, 0, 0}}, {"void", {5, 5, 5}}}, rugd, "L")
          .ok());
}

TEST(ColourMaskTest, RecolouredLabelmapMapsColoursToOntologyIds) {
  const data::Ontology& rugd = data::Ontology::Rugd();
  // The annotator recoloured grass in CVAT; the name still decides.
  const auto bound = BindLabelmap(
      {{"background", {0, 0, 0}}, {"grass", {7, 7, 7}}, {"tree", {0, 255, 0}}},
      rugd, "task/labelmap.txt");
  ASSERT_TRUE(bound.ok()) << bound.status();
  cv::Mat rgb(3, 4, CV_8UC3, cv::Scalar(0, 0, 0));
  rgb.at<cv::Vec3b>(1, 2) = {7, 7, 7};
  rgb.at<cv::Vec3b>(2, 3) = {0, 255, 0};
  const auto ids = DecodeColourMask(RgbPng(rgb), *bound, "m.png");
  ASSERT_TRUE(ids.ok()) << ids.status();
  cv::Mat expected(3, 4, CV_8UC1, cv::Scalar(0));
  expected.at<uchar>(1, 2) = 3;  // grass
  expected.at<uchar>(2, 3) = 4;  // tree
  EXPECT_EQ(cv::countNonZero(*ids != expected), 0);

  // Grass's ontology colour is now unknown: named with file and pixel.
  rgb.at<cv::Vec3b>(2, 1) = {0, 102, 0};
  const auto unknown = DecodeColourMask(RgbPng(rgb), *bound, "m.png");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unknown.status().message(), HasSubstr("m.png: "));
  EXPECT_THAT(unknown.status().message(), HasSubstr("(0,102,0)"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("pixel (1,2)"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("task/labelmap.txt"));
}

TEST(ColourMaskTest, RefusesGreyAlphaAndNonPng) {
  const data::Ontology& rugd = data::Ontology::Rugd();
  std::vector<uchar> grey;
  ASSERT_TRUE(
      cv::imencode(".png", cv::Mat(2, 2, CV_8UC1, cv::Scalar(3)), grey));
  const auto g =
      DecodeColourMask(std::string(grey.begin(), grey.end()), rugd, "g.png");
  ASSERT_FALSE(g.ok());
  EXPECT_THAT(g.status().message(), HasSubstr("g.png: "));
  EXPECT_THAT(g.status().message(), HasSubstr("1 channel"));
  std::vector<uchar> alpha;
  ASSERT_TRUE(
      cv::imencode(".png", cv::Mat(2, 2, CV_8UC4, cv::Scalar(0)), alpha));
  EXPECT_FALSE(
      DecodeColourMask(std::string(alpha.begin(), alpha.end()), rugd, "a.png")
          .ok());
  EXPECT_FALSE(DecodeColourMask("GIF89a", rugd, "x.png").ok());
}

TEST(ColourMaskTest, RealRugdLabelDecodesAndRoundTripsThroughIds) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const data::Ontology& rugd = data::Ontology::Rugd();
  const fs::path label = data / "rugd/RUGD_annotations/creek/creek_00001.png";
  const auto png = io::ReadFileBytes(label);
  ASSERT_TRUE(png.ok());
  const auto ids = DecodeColourMask(*png, rugd, label.string());
  ASSERT_TRUE(ids.ok()) << ids.status();
  EXPECT_EQ(ids->cols, 688);
  EXPECT_EQ(ids->rows, 550);
  // Independent reference: core's reader of colour-coded labels.
  const auto reference = data::ReadLabelMap(label, rugd);
  ASSERT_TRUE(reference.ok()) << reference.status();
  EXPECT_EQ(cv::countNonZero(*ids != *reference), 0);
  // The grey id PNG sent to the server decodes to the same ids.
  const auto encoded = EncodeIdPng(*ids);
  ASSERT_TRUE(encoded.ok());
  const auto back = data::DecodeLabelMap(*encoded, rugd);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(cv::countNonZero(*back != *ids), 0);
}

TEST(CvatStemTest, FormatsAndParsesSequencesWithUnderscores) {
  EXPECT_EQ(CvatStem({"creek", 1}), "creek_000001");
  EXPECT_EQ(CvatStem({"park_2", 1234567}), "park_2_1234567");
  EXPECT_EQ(*ParseCvatStem("creek_000001"), (FrameRef{"creek", 1}));
  EXPECT_EQ(*ParseCvatStem("park_2_000501"), (FrameRef{"park_2", 501}));
  EXPECT_EQ(*ParseCvatStem("trail-7_12"), (FrameRef{"trail-7", 12}));
  for (const char* bad : {"creek", "_000001", "creek_", "creek_00a1",
                          "creek_99999999999999999999999"}) {
    const auto parsed = ParseCvatStem(bad);
    ASSERT_FALSE(parsed.ok()) << bad;
    EXPECT_THAT(parsed.status().message(), HasSubstr(absl::StrCat("'", bad)));
  }
}

TEST(CvatStemTest, ImageSetAndLegend) {
  EXPECT_EQ(FormatCvatImageSet({"a_000001", "b_000002"}),
            "a_000001\nb_000002\n");
  const std::string legend = FormatColourLegend(data::Ontology::Rugd());
  EXPECT_EQ(legend.substr(0, 30), "0 void 0 0 0\n1 dirt 108 64 20\n");
}

TEST(ListCvatMasksTest, ResolvesStemsThroughManifestThenPattern) {
  testing::ScopedTempDir tmp;
  const fs::path dir = tmp.path();
  EXPECT_EQ(ListCvatMasks(*FileTree::Open(dir)).status().code(),
            absl::StatusCode::kNotFound);
  fs::create_directories(dir / "SegmentationClass");
  std::ofstream(dir / "SegmentationClass/zeta_000004.png") << "x";
  std::ofstream(dir / "SegmentationClass/renamed.png") << "x";
  std::ofstream(dir / "SegmentationClass/notes.txt") << "ignored";
  std::ofstream(dir / "manifest.json")
      << R"({"picks": [{"sequence": "alpha", "index": 9, "stem": "renamed"},
                       {"sequence": "alpha", "index": 2, "file": "alpha/2.png"}]})";
  const auto masks = ListCvatMasks(*FileTree::Open(dir));
  ASSERT_TRUE(masks.ok()) << masks.status();
  ASSERT_EQ(masks->size(), 2u);
  EXPECT_EQ((*masks)[0].frame, (FrameRef{"alpha", 9}));
  EXPECT_EQ((*masks)[0].file, "SegmentationClass/renamed.png");
  EXPECT_EQ((*masks)[1].frame, (FrameRef{"zeta", 4}));

  // Two files naming one frame, and a stem naming none.
  std::ofstream(dir / "SegmentationClass/zeta_4.png") << "x";
  const auto twice = ListCvatMasks(*FileTree::Open(dir));
  ASSERT_FALSE(twice.ok());
  EXPECT_THAT(twice.status().message(), HasSubstr("both name frame zeta/4"));
  fs::remove(dir / "SegmentationClass/zeta_4.png");
  std::ofstream(dir / "SegmentationClass/preview.png") << "x";
  const auto stray = ListCvatMasks(*FileTree::Open(dir));
  ASSERT_FALSE(stray.ok());
  EXPECT_THAT(stray.status().message(), HasSubstr("preview.png: "));
}

// An 8x6 RUGD mask: the top row background (black), columns < 4 grass,
// the rest tree, in the colours `colours` gives those names.
cv::Mat PaintedMask(const std::map<std::string, data::Rgb>& colours) {
  cv::Mat rgb(6, 8, CV_8UC3);
  for (int y = 0; y < rgb.rows; ++y) {
    for (int x = 0; x < rgb.cols; ++x) {
      const data::Rgb c = colours.at(y == 0  ? "background"
                                     : x < 4 ? "grass"
                                             : "tree");
      rgb.at<cv::Vec3b>(y, x) = {c[0], c[1], c[2]};
    }
  }
  return rgb;
}

// The files of a CVAT "Segmentation mask 1.1" export of a task made from an
// archive that kept its JPEGImages/ folder, as CVAT writes them: the item
// ids hold the folder, so masks nest as SegmentationClass/JPEGImages/, the
// labelmap is sorted by name (datumaro's VOC exporter sorts the label map
// it is given), and frame creek_000002, left unannotated, has no mask.
std::map<std::string, std::string> CvatExport(
    const std::map<std::string, data::Rgb>& colours) {
  std::string labelmap = "# label:color_rgb:parts:actions\n";
  for (const auto& [name, c] : colours) {  // std::map: sorted by name.
    labelmap += absl::StrCat(name, ":", c[0], ",", c[1], ",", c[2], "::\n");
  }
  const std::string mask = RgbPng(PaintedMask(colours));
  return {
      {"labelmap.txt", labelmap},
      {"ImageSets/Segmentation/default.txt",
       "JPEGImages/creek_000001\nJPEGImages/creek_000002\n"
       "JPEGImages/creek_000003\n"},
      {"SegmentationClass/JPEGImages/creek_000001.png", mask},
      {"SegmentationClass/JPEGImages/creek_000003.png", mask},
      {"SegmentationObject/JPEGImages/creek_000001.png", mask},
      {"SegmentationObject/JPEGImages/creek_000003.png", mask},
  };
}

TEST(CvatExportTest, NestedMasksAndAnAlphabeticalLabelmapFromZipOrFolder) {
  testing::ScopedTempDir tmp;
  const data::Ontology& rugd = data::Ontology::Rugd();
  // CVAT's order puts "background" after "asphalt"; tree is recoloured.
  const std::map<std::string, data::Rgb> colours = {{"asphalt", {64, 64, 64}},
                                                    {"background", {0, 0, 0}},
                                                    {"grass", {0, 102, 0}},
                                                    {"tree", {1, 2, 3}}};
  const std::map<std::string, std::string> files = CvatExport(colours);
  const fs::path zip_path = tmp.path() / "export.zip";
  {
    auto zip = FileTreeWriter::Create(zip_path);
    ASSERT_TRUE(zip.ok()) << zip.status();
    for (const auto& [name, bytes] : files)
      ASSERT_TRUE((*zip)->Write(name, bytes).ok());
    ASSERT_TRUE((*zip)->Finish().ok());
  }
  const fs::path folder = tmp.path() / "export";
  for (const auto& [name, bytes] : files) {
    fs::create_directories((folder / name).parent_path());
    std::ofstream(folder / name, std::ios::binary) << bytes;
  }
  cv::Mat expected(6, 8, CV_8UC1);
  for (int y = 0; y < 6; ++y) {
    for (int x = 0; x < 8; ++x) {
      const char* name = y == 0 ? "void" : x < 4 ? "grass" : "tree";
      for (const data::ClassInfo& c : rugd.classes()) {
        if (c.name == name) expected.at<uchar>(y, x) = c.id;
      }
    }
  }
  for (const fs::path& path : {zip_path, folder}) {
    SCOPED_TRACE(path.string());
    const absl::StatusOr<FileTree> task = FileTree::Open(path);
    ASSERT_TRUE(task.ok()) << task.status();
    const auto entries = ParseCvatLabelmap(*task->Read("labelmap.txt"));
    ASSERT_TRUE(entries.ok()) << entries.status();
    ASSERT_EQ(entries->size(), 4u);
    EXPECT_EQ((*entries)[0].name, "asphalt");
    const auto bound = BindLabelmap(*entries, rugd, task->Name("labelmap.txt"));
    ASSERT_TRUE(bound.ok()) << bound.status();
    const auto masks = ListCvatMasks(*task);
    ASSERT_TRUE(masks.ok()) << masks.status();
    // creek_000002 has no mask and is not listed; SegmentationObject is not
    // read.
    ASSERT_EQ(masks->size(), 2u);
    EXPECT_EQ((*masks)[0].frame, (FrameRef{"creek", 1}));
    EXPECT_EQ((*masks)[0].file,
              "SegmentationClass/JPEGImages/creek_000001.png");
    EXPECT_EQ((*masks)[1].frame, (FrameRef{"creek", 3}));
    for (const CvatMask& mask : *masks) {
      const auto ids = DecodeColourMask(*task->Read(mask.file), *bound,
                                        task->Name(mask.file));
      ASSERT_TRUE(ids.ok()) << ids.status();
      EXPECT_EQ(cv::countNonZero(*ids != expected), 0);
    }
  }
  // The same stem in two folders is one frame twice.
  fs::create_directories(folder / "SegmentationClass/other");
  fs::copy_file(folder / "SegmentationClass/JPEGImages/creek_000001.png",
                folder / "SegmentationClass/other/creek_000001.png");
  const auto twice = ListCvatMasks(*FileTree::Open(folder));
  ASSERT_FALSE(twice.ok());
  EXPECT_THAT(twice.status().message(), HasSubstr("both name frame creek/1"));
}

TEST(FileTreeTest, NamesFilesAndRefusesWhatIsNeitherFolderNorZip) {
  testing::ScopedTempDir tmp;
  EXPECT_EQ(FileTree::Open(tmp.path() / "missing").status().code(),
            absl::StatusCode::kNotFound);
  std::ofstream(tmp.path() / "notes.txt") << "not a zip";
  const auto text = FileTree::Open(tmp.path() / "notes.txt");
  EXPECT_EQ(text.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(text.status().message(), HasSubstr("neither a folder nor a ZIP"));
  const auto folder = FileTree::Open(tmp.path());
  ASSERT_TRUE(folder.ok());
  EXPECT_EQ(folder->Name("a/b.png"), (tmp.path() / "a/b.png").string());
  EXPECT_EQ(folder->Read("nope.png").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_TRUE(HasExtension("X.ZIP", ".zip"));
  EXPECT_FALSE(HasExtension("x.zip.txt", ".zip"));
}

}  // namespace
}  // namespace transeg::client
