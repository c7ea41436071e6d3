// `transeg picks` and `transeg push-masks` run as the CLI runs them
// (RunPicks / RunPushMasks with the words of a command line), against a
// remote server and embedded over the same store: the folders they write
// must be byte-identical, and the masks pushed back must land in the store.
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "client/commands/commands.h"
#include "client/io/annotation_formats.h"
#include "client/io/file_tree.h"
#include "client/rpc/client.h"
#include "core/data/ontology.h"
#include "core/io/file.h"
#include "core/store/sqlite_store.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "server/server.h"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

// Every regular file under `dir`, by relative path, with its bytes.
std::map<std::string, std::string> Tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file())
      out[fs::relative(e.path(), dir).generic_string()] =
          *io::ReadFileBytes(e.path());
  }
  return out;
}

class PicksCommandTest : public ::testing::Test {
 protected:
  fs::path store_dir() const { return tmp_.path() / "store"; }

  // Starts a server on 127.0.0.1:0, which stays up for remote commands.
  void StartServer() {
    server::ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = store_dir();
    auto server = server::Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }

  // Uploads the first `count` blackswan frames through a new server.
  void StartAndUpload(const fs::path& data, int count) {
    ASSERT_NO_FATAL_FAILURE(StartServer());
    auto client = Client::Connect(server_->target());
    auto upload = client->StartUpload();
    for (int i = 0; i < count; ++i) {
      v1::Frame frame;
      frame.set_sequence_id("blackswan");
      frame.set_index(i);
      auto bytes =
          io::ReadFileBytes(data / "davis2016/JPEGImages/480p/blackswan" /
                            absl::StrFormat("%05d.jpg", i));
      ASSERT_TRUE(bytes.ok());
      frames_.push_back(*bytes);
      frame.set_image(*bytes);
      ASSERT_TRUE(upload->Write(frame));
    }
    ASSERT_TRUE(upload->Finish().ok());
  }

  testing::ScopedTempDir tmp_;
  std::unique_ptr<server::Server> server_;
  std::vector<std::string> frames_;
};

TEST_F(PicksCommandTest, RemoteAndEmbeddedWriteTheSameFolder) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartAndUpload(data, 16);
  const fs::path remote = tmp_.path() / "remote";
  const fs::path embedded = tmp_.path() / "embedded";
  ASSERT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "4", "--out",
                      remote.string(), "--server", server_->target(),
                      "--no-progress"}),
            0);
  server_.reset();  // The embedded run opens the same store.
  ASSERT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "4", "--out",
                      embedded.string(), "--data-dir", store_dir().string(),
                      "--no-progress"}),
            0);
  const auto a = Tree(remote);
  const auto b = Tree(embedded);
  EXPECT_EQ(a, b);
  ASSERT_EQ(a.size(), 5u);  // Four frames and the manifest.

  const nlohmann::json manifest = nlohmann::json::parse(a.at("manifest.json"));
  EXPECT_EQ(manifest["round"], 0);
  EXPECT_EQ(manifest["strategy"], "propagation");  // The default.
  ASSERT_EQ(manifest["picks"].size(), 4u);
  for (size_t k = 0; k < 4; ++k) {
    const nlohmann::json& p = manifest["picks"][k];
    EXPECT_EQ(p["rank"], static_cast<int>(k));
    EXPECT_EQ(p["sequence"], "blackswan");
    const int64_t index = p["index"];
    EXPECT_EQ(p["file"], absl::StrFormat("blackswan/%06d.jpg", index));
    EXPECT_EQ(a.at(p["file"]), frames_[index]);  // The stored bytes.
    EXPECT_EQ(p["batch"].size(), 2u);
  }
  // The DP's keyframes come in frame order, each scored with the predicted
  // error of the set.
  for (size_t k = 1; k < 4; ++k) {
    EXPECT_LT(manifest["picks"][k - 1]["index"], manifest["picks"][k]["index"]);
    EXPECT_EQ(manifest["picks"][k]["score"], manifest["picks"][0]["score"]);
  }
  EXPECT_GT(manifest["picks"][0]["score"].get<double>(), 0.0);

  // The annotation tool saves masks beside the picks; push-masks finds
  // them through the manifest (two of the four are done).
  const fs::path masks = embedded / "blackswan" / "masks";
  fs::create_directories(masks);
  std::vector<int64_t> annotated;
  for (size_t k : {1, 3}) {
    const int64_t index = manifest["picks"][k]["index"];
    annotated.push_back(index);
    fs::copy_file(data / "davis2016/Annotations/480p/blackswan" /
                      absl::StrFormat("%05d.png", index),
                  masks / absl::StrFormat("%06d.png", index));
  }
  ASSERT_EQ(RunPushMasks({embedded.string(), "--sequence", "blackswan",
                          "--ontology", "davis", "--annotator", "ann",
                          "--data-dir", store_dir().string(), "--no-progress"}),
            0);
  {
    auto store = store::OpenSqliteStore({.data_dir = store_dir()});
    ASSERT_TRUE(store.ok());
    auto stored =
        (*store)->ListMasks("blackswan", store::MaskKind::kAnnotation);
    ASSERT_TRUE(stored.ok());
    ASSERT_EQ(stored->size(), 2u);
    std::sort(annotated.begin(), annotated.end());
    EXPECT_EQ((*stored)[0].index, annotated[0]);
    EXPECT_EQ((*stored)[1].index, annotated[1]);
    EXPECT_EQ((*stored)[0].author, "ann");
  }

  // Round 1 with the label-entropy student skips everything picked.
  const fs::path round1 = tmp_.path() / "round1";
  ASSERT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "2", "--round",
                      "1", "--strategy", "diversity_uncertainty", "--lambda",
                      "30", "--out", round1.string(), "--data-dir",
                      store_dir().string(), "--no-progress"}),
            0);
  const nlohmann::json second =
      nlohmann::json::parse(*io::ReadFileBytes(round1 / "manifest.json"));
  EXPECT_EQ(second["strategy"], "diversity+uncertainty");
  ASSERT_EQ(second["picks"].size(), 2u);
  for (const nlohmann::json& p : second["picks"]) {
    EXPECT_GT(p["uncertainty"].get<double>(), 0.0);
    for (const nlohmann::json& q : manifest["picks"])
      EXPECT_NE(p["index"], q["index"]);
  }
  // "uncertainty", the flag's older name, still means eq. 3.
  const fs::path round2 = tmp_.path() / "round2";
  ASSERT_EQ(
      RunPicks({"--sequence", "blackswan", "--budget", "1", "--round", "2",
                "--strategy", "uncertainty", "--out", round2.string(),
                "--data-dir", store_dir().string(), "--no-progress"}),
      0);
  EXPECT_EQ(nlohmann::json::parse(
                *io::ReadFileBytes(round2 / "manifest.json"))["strategy"],
            "diversity+uncertainty");
}

// --strategy names each strategy in both forms: remote and embedded runs
// write the same folder, and each strategy's picks are its own.
TEST_F(PicksCommandTest, StrategyFlagInBothForms) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartAndUpload(data, 16);
  std::map<std::string, nlohmann::json> manifests;
  for (const std::string strategy : {"propagation", "diversity"}) {
    const fs::path remote = tmp_.path() / ("remote-" + strategy);
    const fs::path embedded = tmp_.path() / ("embedded-" + strategy);
    ASSERT_NO_FATAL_FAILURE(StartServer());
    ASSERT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "4",
                        "--strategy", strategy, "--out", remote.string(),
                        "--server", server_->target(), "--no-progress"}),
              0)
        << strategy;
    server_.reset();
    ASSERT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "4",
                        "--strategy", strategy, "--out", embedded.string(),
                        "--data-dir", store_dir().string(), "--no-progress"}),
              0)
        << strategy;
    const auto a = Tree(remote);
    EXPECT_EQ(a, Tree(embedded)) << strategy;
    manifests[strategy] = nlohmann::json::parse(a.at("manifest.json"));
    EXPECT_EQ(manifests[strategy]["strategy"], strategy);
  }
  // Eq. 2 starts at the first stored frame; its second pick is the
  // farthest one, with a diversity of its own.
  const nlohmann::json& fps = manifests["diversity"]["picks"];
  ASSERT_EQ(fps.size(), 4u);
  EXPECT_EQ(fps[0]["index"], 0);
  EXPECT_GT(fps[1]["diversity"].get<double>(), 0.0);
  const nlohmann::json& dp = manifests["propagation"]["picks"];
  ASSERT_EQ(dp.size(), 4u);
  EXPECT_EQ(dp[1]["diversity"].get<double>(), 0.0);
  std::vector<int64_t> dp_indices, fps_indices;
  for (const auto& p : dp) dp_indices.push_back(p["index"]);
  for (const auto& p : fps) fps_indices.push_back(p["index"]);
  std::sort(fps_indices.begin(), fps_indices.end());
  EXPECT_NE(dp_indices, fps_indices);
  // A lambda with the default strategy is refused by the server.
  EXPECT_EQ(RunPicks({"--sequence", "blackswan", "--budget", "2", "--lambda",
                      "30", "--out", (tmp_.path() / "lambda").string(),
                      "--data-dir", store_dir().string(), "--no-progress"}),
            1);
}

TEST_F(PicksCommandTest, PushMasksTakesAFolderNamedByIndex) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartAndUpload(data, 8);
  const fs::path dir = tmp_.path() / "labels";
  fs::create_directories(dir);
  const fs::path gt = data / "davis2016/Annotations/480p/blackswan";
  fs::copy_file(gt / "00003.png", dir / "000003.png");
  fs::copy_file(gt / "00005.png", dir / "5.png");
  std::ofstream(dir / "notes.txt") << "ignored";
  std::ofstream(dir / "preview.png") << "ignored: no index";
  const std::vector<std::string> args = {
      dir.string(),      "--sequence",   "blackswan",    "--ontology",
      "davis",           "--kind",       "ground-truth", "--server",
      server_->target(), "--no-progress"};
  ASSERT_EQ(RunPushMasks(args), 0);
  ASSERT_EQ(RunPushMasks(args), 0);  // Unchanged the second time.
  // The same files as a ZIP push the same masks; a PNG in a subfolder is
  // no mask of a plain folder.
  {
    auto zip = FileTreeWriter::Create(tmp_.path() / "labels.zip");
    ASSERT_TRUE(zip.ok()) << zip.status();
    for (const auto& [file, bytes] : Tree(dir))
      ASSERT_TRUE((*zip)->Write(file, bytes).ok());
    ASSERT_TRUE((*zip)->Write("sub/7.png", "not read").ok());
    ASSERT_TRUE((*zip)->Finish().ok());
  }
  std::vector<std::string> zipped = args;
  zipped[0] = (tmp_.path() / "labels.zip").string();
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(RunPushMasks(zipped), 0);
  EXPECT_THAT(::testing::internal::GetCapturedStdout(),
              ::testing::HasSubstr("2 masks sent, 0 stored, 2 unchanged"));
  // A mask of a frame that is not stored fails, naming the file.
  fs::copy_file(gt / "00012.png", dir / "12.png");
  EXPECT_EQ(RunPushMasks(args), 1);
  // An undecodable PNG fails before anything is sent.
  fs::remove(dir / "12.png");
  std::ofstream(dir / "6.png") << "not a png";
  EXPECT_EQ(RunPushMasks(args), 1);
  server_.reset();
  auto store = store::OpenSqliteStore({.data_dir = store_dir()});
  ASSERT_TRUE(store.ok());
  auto stored = (*store)->ListMasks("blackswan", store::MaskKind::kGroundTruth);
  ASSERT_TRUE(stored.ok());
  ASSERT_EQ(stored->size(), 2u);
  EXPECT_EQ((*stored)[0].index, 3);
  EXPECT_EQ((*stored)[1].index, 5);
}

// The annotated RUGD frame of each sequence (RUGD_frames-with-annotations/
// S/S_00001.png) as frame 1 of sequence S, through a new server.
void UploadRugd(const std::string& target, const fs::path& data,
                const std::vector<std::string>& sequences) {
  auto client = Client::Connect(target);
  ASSERT_NE(client, nullptr);
  auto upload = client->StartUpload();
  for (const std::string& s : sequences) {
    v1::Frame frame;
    frame.set_sequence_id(s);
    frame.set_index(1);
    auto bytes = io::ReadFileBytes(data / "rugd/RUGD_frames-with-annotations" /
                                   s / (s + "_00001.png"));
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    frame.set_image(*bytes);
    ASSERT_TRUE(upload->Write(frame));
  }
  ASSERT_TRUE(upload->Finish().ok());
}

// A RUGD ground-truth colour label as an RGB image (R,G,B order).
cv::Mat RugdLabelRgb(const fs::path& data, const std::string& sequence) {
  const cv::Mat bgr = cv::imread(
      (data / "rugd/RUGD_annotations" / sequence / (sequence + "_00001.png"))
          .string(),
      cv::IMREAD_COLOR);
  cv::Mat rgb;
  if (!bgr.empty()) cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

void WriteRgbPng(const fs::path& path, const cv::Mat& rgb) {
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  ASSERT_TRUE(cv::imwrite(path.string(), bgr));
}

// The stored annotation of frame 1 of `sequence`, as RUGD ids.
cv::Mat StoredAnnotation(const fs::path& store_dir,
                         const std::string& sequence) {
  auto store = store::OpenSqliteStore({.data_dir = store_dir});
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return {};
  auto png = (*store)->ReadMask(sequence, 1, store::MaskKind::kAnnotation);
  EXPECT_TRUE(png.ok()) << png.status();
  if (!png.ok()) return {};
  auto ids = data::DecodeLabelMap(*png, data::Ontology::Rugd());
  EXPECT_TRUE(ids.ok()) << ids.status();
  return ids.ok() ? *ids : cv::Mat();
}

// Issue 9's round trip: picks writes a CVAT task, the annotator paints a
// mask (a RUGD ground truth, edited) in a recoloured labelmap, push-masks
// reads it back, and the store holds exactly the edit.
TEST_F(PicksCommandTest, CvatMaskRoundTripWithRugd) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const data::Ontology& rugd = data::Ontology::Rugd();
  ASSERT_NO_FATAL_FAILURE(StartServer());
  ASSERT_NO_FATAL_FAILURE(
      UploadRugd(server_->target(), data, {"creek", "park-1", "trail-3"}));
  const fs::path task = tmp_.path() / "task";
  ASSERT_EQ(RunPicks({"--sequence", "creek,park-1", "--budget", "1", "--format",
                      "cvat-mask", "--ontology", "rugd", "--out", task.string(),
                      "--server", server_->target(), "--no-progress"}),
            0);
  EXPECT_EQ(*io::ReadFileBytes(task / "labelmap.txt"),
            *FormatCvatLabelmap(rugd));
  EXPECT_EQ(*io::ReadFileBytes(task / "ImageSets/Segmentation/default.txt"),
            "creek_000001\npark-1_000001\n");
  EXPECT_EQ(*io::ReadFileBytes(task / "JPEGImages/creek_000001.png"),
            *io::ReadFileBytes(data / "rugd/RUGD_frames-with-annotations/creek/"
                                      "creek_00001.png"));
  EXPECT_TRUE(fs::exists(task / "JPEGImages/park-1_000001.png"));
  const nlohmann::json manifest =
      nlohmann::json::parse(*io::ReadFileBytes(task / "manifest.json"));
  EXPECT_EQ(manifest["format"], "cvat-mask");
  EXPECT_EQ(manifest["ontology"], "rugd");
  ASSERT_EQ(manifest["picks"].size(), 2u);
  EXPECT_EQ(manifest["picks"][0]["stem"], "creek_000001");
  EXPECT_EQ(manifest["picks"][0]["file"], "JPEGImages/creek_000001.png");

  // The annotation: creek's ground truth with a rectangle of rock painted
  // over it, in a labelmap where the annotator recoloured tree.
  cv::Mat edited = RugdLabelRgb(data, "creek");
  ASSERT_FALSE(edited.empty());
  const cv::Mat original = edited.clone();
  const data::ClassInfo& rock = *rugd.Find(21);
  const data::ClassInfo& tree = *rugd.Find(4);
  cv::rectangle(edited, cv::Rect(100, 50, 120, 80),
                cv::Scalar(rock.colour[0], rock.colour[1], rock.colour[2]),
                cv::FILLED);
  const auto expected = rugd.ColoursToIds(edited);
  ASSERT_TRUE(expected.ok()) << expected.status();
  const auto before = rugd.ColoursToIds(original);
  ASSERT_TRUE(before.ok());
  ASSERT_GT(cv::countNonZero(*expected != *before), 1000);  // It edits.
  const cv::Scalar tree_rgb(tree.colour[0], tree.colour[1], tree.colour[2]);
  // Tree pixels in the annotator's colour 1,2,3.
  const auto recolour_tree = [&](const cv::Mat& rgb) {
    cv::Mat is_tree;
    cv::inRange(rgb, tree_rgb, tree_rgb, is_tree);
    EXPECT_GT(cv::countNonZero(is_tree), 0);
    cv::Mat out = rgb.clone();
    out.setTo(cv::Scalar(1, 2, 3), is_tree);
    return out;
  };
  const cv::Mat painted = recolour_tree(edited);
  std::string labelmap = *io::ReadFileBytes(task / "labelmap.txt");
  const size_t at = labelmap.find("\ntree:0,255,0::");
  ASSERT_NE(at, std::string::npos);
  labelmap.replace(at, 15, "\ntree:1,2,3::");
  std::ofstream(task / "labelmap.txt", std::ios::trunc) << labelmap;
  fs::create_directories(task / "SegmentationClass");
  ASSERT_NO_FATAL_FAILURE(
      WriteRgbPng(task / "SegmentationClass/creek_000001.png", painted));

  // park-1's mask holds a colour the labelmap lacks: refused, naming the
  // file, the colour and its first pixel, and nothing is sent.
  const cv::Mat park = RugdLabelRgb(data, "park-1");
  ASSERT_FALSE(park.empty());
  cv::Mat stray = recolour_tree(park);
  stray.at<cv::Vec3b>(7, 5) = {9, 9, 9};
  const fs::path stray_path = task / "SegmentationClass/park-1_000001.png";
  ASSERT_NO_FATAL_FAILURE(WriteRgbPng(stray_path, stray));
  const std::vector<std::string> push = {
      task.string(), "--format",    "cvat-mask", "--ontology",
      "rugd",        "--annotator", "ann",       "--no-progress"};
  std::vector<std::string> remote = push;
  remote.insert(remote.end(), {"--server", server_->target()});
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(RunPushMasks(remote), 1);
  const std::string error = ::testing::internal::GetCapturedStderr();
  EXPECT_THAT(error, ::testing::HasSubstr("INVALID_ARGUMENT"));
  EXPECT_THAT(error, ::testing::HasSubstr(stray_path.string()));
  EXPECT_THAT(error, ::testing::HasSubstr("(9,9,9) at pixel (5,7)"));
  server_.reset();
  {
    auto store = store::OpenSqliteStore({.data_dir = store_dir()});
    ASSERT_TRUE(store.ok());
    EXPECT_TRUE(
        (*store)->ListMasks("creek", store::MaskKind::kAnnotation)->empty());
  }

  // Without the stray mask the push goes through (embedded this time).
  fs::remove(stray_path);
  std::vector<std::string> embedded = push;
  embedded.insert(embedded.end(), {"--data-dir", store_dir().string()});
  ASSERT_EQ(RunPushMasks(embedded), 0);
  const cv::Mat stored = StoredAnnotation(store_dir(), "creek");
  ASSERT_EQ(stored.size(), expected->size());
  EXPECT_EQ(cv::countNonZero(stored != *expected), 0);
  EXPECT_EQ(stored.at<uchar>(60, 110), 21);  // Inside the rock rectangle.

  // --format colour: picks adds the colour legend; the annotator saves a
  // RUGD colour label into the picks folder.
  const fs::path colour_picks = tmp_.path() / "colour-picks";
  ASSERT_EQ(
      RunPicks({"--sequence", "trail-3", "--budget", "1", "--format", "colour",
                "--ontology", "rugd", "--out", colour_picks.string(),
                "--data-dir", store_dir().string(), "--no-progress"}),
      0);
  EXPECT_EQ(*io::ReadFileBytes(colour_picks / "colours.txt"),
            FormatColourLegend(rugd));
  ASSERT_TRUE(fs::exists(colour_picks / "trail-3/000001.png"));
  const fs::path label =
      data / "rugd/RUGD_annotations/trail-3/trail-3_00001.png";
  fs::create_directories(colour_picks / "trail-3/masks");
  fs::copy_file(label, colour_picks / "trail-3/masks/000001.png");
  const std::vector<std::string> colour_push = {
      "--format",     "colour", "--sequence", "trail-3",
      "--ontology",   "rugd",   "--data-dir", store_dir().string(),
      "--no-progress"};
  std::vector<std::string> args = {colour_picks.string()};
  args.insert(args.end(), colour_push.begin(), colour_push.end());
  ASSERT_EQ(RunPushMasks(args), 0);
  const auto reference = data::ReadLabelMap(label, rugd);
  ASSERT_TRUE(reference.ok()) << reference.status();
  const cv::Mat trail = StoredAnnotation(store_dir(), "trail-3");
  ASSERT_EQ(trail.size(), reference->size());
  EXPECT_EQ(cv::countNonZero(trail != *reference), 0);

  // And a plain folder named by index, where a colour no RUGD class has is
  // refused with the file, the colour, the pixel and the ontology.
  const fs::path colour_dir = tmp_.path() / "colour";
  fs::create_directories(colour_dir);
  cv::Mat off = RugdLabelRgb(data, "trail-3");
  off.at<cv::Vec3b>(3, 4) = {1, 2, 3};
  ASSERT_NO_FATAL_FAILURE(WriteRgbPng(colour_dir / "1.png", off));
  args = {colour_dir.string()};
  args.insert(args.end(), colour_push.begin(), colour_push.end());
  ::testing::internal::CaptureStderr();
  EXPECT_EQ(RunPushMasks(args), 1);
  const std::string colour_error = ::testing::internal::GetCapturedStderr();
  EXPECT_THAT(colour_error,
              ::testing::HasSubstr((colour_dir / "1.png").string()));
  EXPECT_THAT(colour_error, ::testing::HasSubstr("(1,2,3) at pixel (4,3)"));
  EXPECT_THAT(colour_error, ::testing::HasSubstr("ontology 'rugd'"));
}

// Issue 18: the ZIPs CVAT takes and gives. picks writes the task as a ZIP
// holding exactly the files of the folder form; CVAT's export of it (a
// task made from that archive keeps JPEGImages/ in its image names, so the
// masks nest under SegmentationClass/JPEGImages/; the labelmap sorted by
// name; no PNG for the frame nobody annotated) is pushed as the ZIP itself.
TEST_F(PicksCommandTest, CvatZipBothWays) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const data::Ontology& rugd = data::Ontology::Rugd();
  ASSERT_NO_FATAL_FAILURE(StartServer());
  ASSERT_NO_FATAL_FAILURE(
      UploadRugd(server_->target(), data, {"creek", "park-1"}));
  const std::vector<std::string> picks = {
      "--sequence", "creek,park-1",    "--budget",     "1",
      "--format",   "cvat-mask",       "--ontology",   "rugd",
      "--server",   server_->target(), "--no-progress"};
  const fs::path task_zip = tmp_.path() / "task.zip";
  const fs::path task_dir = tmp_.path() / "task";
  for (const fs::path& out : {task_zip, task_dir}) {
    std::vector<std::string> args = picks;
    args.insert(args.end(), {"--out", out.string()});
    ASSERT_EQ(RunPicks(args), 0);
  }
  EXPECT_FALSE(fs::exists(tmp_.path() / "task.zip.partial"));
  const absl::StatusOr<FileTree> zip = FileTree::Open(task_zip);
  ASSERT_TRUE(zip.ok()) << zip.status();
  std::map<std::string, std::string> zipped;
  for (const std::string& file : zip->files()) zipped[file] = *zip->Read(file);
  EXPECT_EQ(zipped, Tree(task_dir));
  EXPECT_EQ(zipped.count("JPEGImages/creek_000001.png"), 1u);

  // CVAT's export: alphabetical labelmap (tree recoloured), creek's mask
  // nested, park-1 unannotated.
  const auto entries = ParseCvatLabelmap(zipped.at("labelmap.txt"));
  ASSERT_TRUE(entries.ok()) << entries.status();
  std::map<std::string, data::Rgb> colours;
  for (const LabelmapEntry& e : *entries) colours[e.name] = e.colour;
  colours["tree"] = {1, 2, 3};
  std::string labelmap = "# label:color_rgb:parts:actions\n";
  for (const auto& [name, c] : colours) {
    labelmap += absl::StrFormat("%s:%d,%d,%d::\n", name, c[0], c[1], c[2]);
  }
  ASSERT_NE(labelmap.find("asphalt"), std::string::npos);
  ASSERT_LT(labelmap.find("asphalt"), labelmap.find("background"));
  cv::Mat painted = RugdLabelRgb(data, "creek");
  ASSERT_FALSE(painted.empty());
  const auto expected = rugd.ColoursToIds(painted);
  ASSERT_TRUE(expected.ok()) << expected.status();
  const data::ClassInfo& tree = *rugd.Find(4);
  const cv::Scalar tree_rgb(tree.colour[0], tree.colour[1], tree.colour[2]);
  cv::Mat is_tree;
  cv::inRange(painted, tree_rgb, tree_rgb, is_tree);
  ASSERT_GT(cv::countNonZero(is_tree), 0);
  painted.setTo(cv::Scalar(1, 2, 3), is_tree);
  cv::Mat bgr;
  cv::cvtColor(painted, bgr, cv::COLOR_RGB2BGR);
  std::vector<uchar> png;
  ASSERT_TRUE(cv::imencode(".png", bgr, png));
  const fs::path export_zip = tmp_.path() / "export.zip";
  {
    auto out = FileTreeWriter::Create(export_zip);
    ASSERT_TRUE(out.ok()) << out.status();
    ASSERT_TRUE((*out)->Write("labelmap.txt", labelmap).ok());
    ASSERT_TRUE((*out)
                    ->Write("ImageSets/Segmentation/default.txt",
                            "JPEGImages/creek_000001\n"
                            "JPEGImages/park-1_000001\n")
                    .ok());
    ASSERT_TRUE((*out)
                    ->Write("SegmentationClass/JPEGImages/creek_000001.png",
                            std::string(png.begin(), png.end()))
                    .ok());
    ASSERT_TRUE((*out)->Finish().ok());
  }
  ::testing::internal::CaptureStdout();
  ASSERT_EQ(
      RunPushMasks({export_zip.string(), "--format", "cvat-mask", "--ontology",
                    "rugd", "--server", server_->target(), "--no-progress"}),
      0);
  EXPECT_THAT(::testing::internal::GetCapturedStdout(),
              ::testing::HasSubstr("sequence creek: 1 masks sent, 1 stored"));
  server_.reset();
  const cv::Mat stored = StoredAnnotation(store_dir(), "creek");
  ASSERT_EQ(stored.size(), expected->size());
  EXPECT_EQ(cv::countNonZero(stored != *expected), 0);
  auto store = store::OpenSqliteStore({.data_dir = store_dir()});
  ASSERT_TRUE(store.ok());
  EXPECT_TRUE(
      (*store)->ListMasks("park-1", store::MaskKind::kAnnotation)->empty());
}

TEST(PicksCommandFlagsTest, BadFlagsExitNonZero) {
  testing::ScopedTempDir tmp;
  const std::string data_dir = (tmp.path() / "store").string();
  const std::string out = (tmp.path() / "out").string();
  // Usage errors: 2; bad values: 1.
  EXPECT_EQ(RunPicks({"--sequence", "x", "--budgt", "2"}), 2);
  EXPECT_EQ(RunPicks({"--sequence", "x", "--budget", "2", "--global-budget",
                      "3", "--out", out, "--data-dir", data_dir}),
            1);
  EXPECT_EQ(RunPicks({"--budget", "2", "--out", out, "--data-dir", data_dir}),
            1);
  EXPECT_EQ(RunPicks({"--sequence", "x", "--budget", "2", "--strategy", "best",
                      "--out", out, "--data-dir", data_dir}),
            1);
  EXPECT_EQ(RunPicks({"--sequence", "ghost", "--budget", "2", "--out", out,
                      "--data-dir", data_dir, "--no-progress"}),
            1);  // NOT_FOUND from the server.
  EXPECT_EQ(RunPushMasks({out, "--sequence", "x", "--ontology", "nope"}), 1);
  // The annotation formats: unknown names, and cvat-mask without ontology.
  EXPECT_EQ(
      RunPicks({"--sequence", "x", "--budget", "2", "--format", "coco",
                "--ontology", "rugd", "--out", out, "--data-dir", data_dir}),
      1);
  EXPECT_EQ(RunPicks({"--sequence", "x", "--budget", "2", "--format",
                      "cvat-mask", "--out", out, "--data-dir", data_dir}),
            1);
  EXPECT_EQ(RunPushMasks({out, "--sequence", "x", "--ontology", "rugd",
                          "--format", "coco"}),
            1);
  EXPECT_EQ(RunPushMasks({out, "--ontology", "rugd"}), 1);  // No --sequence.
}

}  // namespace
}  // namespace transeg::client
