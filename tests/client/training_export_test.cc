#include "client/commands/training_export.h"

#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <string>

#include "absl/strings/str_format.h"
#include "client/commands/commands.h"
#include "client/io/frame_source.h"
#include "client/rpc/embedded_server.h"
#include "client/rpc/uploader.h"
#include "core/io/file.h"
#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::client {
namespace {

std::string ReadText(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

int CountFiles(const std::filesystem::path& dir) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    n += entry.is_regular_file() ? 1 : 0;
  }
  return n;
}

TrainingExportOptions Options(TrainerLayout layout,
                              std::vector<std::string> sequences = {}) {
  TrainingExportOptions options;
  options.layout = layout;
  options.sequences = std::move(sequences);
  return options;
}

class TrainingExportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<EmbeddedServer>> server =
        EmbeddedServer::Start(data_dir_.path());
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    client_ = Client::Connect(server_->target());
  }

  // Uploads `frames` of `sequence` with the given indices.
  void Upload(const std::string& sequence,
              const std::vector<std::pair<int64_t, std::string>>& frames) {
    std::unique_ptr<Client::UploadStream> stream = client_->StartUpload();
    for (const auto& [index, bytes] : frames) {
      v1::Frame frame;
      frame.set_sequence_id(sequence);
      frame.set_index(index);
      frame.set_image(bytes);
      ASSERT_TRUE(stream->Write(frame));
    }
    ASSERT_TRUE(stream->Finish().ok());
  }

  testing::ScopedTempDir data_dir_;
  testing::ScopedTempDir out_;
  std::unique_ptr<EmbeddedServer> server_;
  std::unique_ptr<Client> client_;
};

// DAVIS blackswan frames 0..11 without frame 5, so the triplet rule has a
// gap to respect.
std::vector<std::pair<int64_t, std::string>> BlackswanWithGap(
    const std::filesystem::path& data) {
  std::vector<std::pair<int64_t, std::string>> frames;
  for (int64_t i = 0; i < 12; ++i) {
    if (i == 5) continue;
    char name[16];
    std::snprintf(name, sizeof(name), "%05d.jpg", static_cast<int>(i));
    absl::StatusOr<std::string> bytes =
        io::ReadFileBytes(data / "davis2016/JPEGImages/480p/blackswan" / name);
    EXPECT_TRUE(bytes.ok()) << bytes.status();
    frames.emplace_back(i, *bytes);
  }
  return frames;
}

TEST_F(TrainingExportTest, DinoLayoutIsOneImageFolderClassWithStride) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const auto frames = BlackswanWithGap(data);
  Upload("blackswan", frames);
  absl::StatusOr<TrainingExportSummary> all = ExportForTraining(
      *client_, Options(TrainerLayout::kDino), out_.path() / "all");
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->frames_written, 11);
  EXPECT_EQ(CountFiles(out_.path() / "all" / "transeg"), 11);
  // 11 frames are no batch of 64 on any of 8 GPUs: warned, with the need.
  EXPECT_EQ(all->dino_iterations_per_epoch, 0);
  ASSERT_EQ(all->warnings.size(), 1u);
  EXPECT_NE(all->warnings[0].find("11 frames give main_dino.py 0 iterations"),
            std::string::npos)
      << all->warnings[0];
  EXPECT_NE(all->warnings[0].find("at least 505 frames"), std::string::npos)
      << all->warnings[0];
  // Byte for byte as uploaded.
  EXPECT_EQ(ReadText(out_.path() / "all/transeg/blackswan_000006.jpg"),
            frames[5].second);

  absl::StatusOr<TrainingExportSummary> strided = ExportForTraining(
      *client_,
      [] {
        auto o = Options(TrainerLayout::kDino);
        o.stride = 3;
        o.dino_gpus = 1;
        o.dino_batch_size_per_gpu = 2;
        return o;
      }(),
      out_.path() / "strided");
  ASSERT_TRUE(strided.ok()) << strided.status();
  // 4 frames on one GPU at 2 per batch are 2 iterations, no warning.
  EXPECT_EQ(strided->dino_iterations_per_epoch, 2);
  EXPECT_TRUE(strided->warnings.empty());
  // Every third stored frame: stored ranks 0, 3, 6, 9 = indices 0, 3, 7, 10.
  EXPECT_EQ(ReadText(out_.path() / "strided/manifest.csv"),
            "file,sequence,index,sha256\n"
            "transeg/blackswan_000000.jpg,blackswan,0," +
                Sha256Hex(frames[0].second) +
                "\n"
                "transeg/blackswan_000003.jpg,blackswan,3," +
                Sha256Hex(frames[3].second) +
                "\n"
                "transeg/blackswan_000007.jpg,blackswan,7," +
                Sha256Hex(frames[6].second) +
                "\n"
                "transeg/blackswan_000010.jpg,blackswan,10," +
                Sha256Hex(frames[9].second) + "\n");
}

TEST_F(TrainingExportTest, MonodepthLayoutHasKittiFoldersAndTripletSplits) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Upload("blackswan", BlackswanWithGap(data));
  absl::StatusOr<TrainingExportSummary> summary = ExportForTraining(
      *client_,
      [] {
        auto o = Options(TrainerLayout::kMonodepth);
        o.val_every = 3;
        o.batch_size = 2;
        return o;
      }(),
      out_.path());
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->frames_written, 11);
  EXPECT_EQ(summary->image_extension, ".jpg");
  EXPECT_EQ(CountFiles(out_.path() / "blackswan/image_02/data"), 11);
  EXPECT_TRUE(std::filesystem::exists(
      out_.path() / "blackswan/image_02/data/0000000011.jpg"));
  // Frames with both neighbours: 1..3 and 7..10 (4 and 6 border the gap, 0
  // and 11 the ends). One in three of these 7 goes to val: 7 / 3 = 2 (no
  // fewer than the batch of 2), spread evenly: triplets k = 3 and 6, where
  // (k + 1) * 2 / 7 steps up.
  EXPECT_EQ(summary->train_triplets, 5);
  EXPECT_EQ(summary->val_triplets, 2);
  const std::filesystem::path split = out_.path() / "splits" / kMonodepthSplit;
  EXPECT_EQ(ReadText(split / "train_files.txt"),
            "blackswan 1 l\nblackswan 2 l\nblackswan 3 l\nblackswan 8 l\n"
            "blackswan 9 l\n");
  EXPECT_EQ(ReadText(split / "val_files.txt"),
            "blackswan 7 l\nblackswan 10 l\n");
}

TEST_F(TrainingExportTest, RefusesWhatTheTrainersCannotRead) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Upload("blackswan", BlackswanWithGap(data));
  Upload("pngs", {{0, testing::NoisePng(64, 48, 1)},
                  {1, testing::NoisePng(64, 48, 2)},
                  {2, testing::NoisePng(64, 48, 3)},
                  {3, testing::NoisePng(64, 48, 4)}});
  TrainingExportOptions all = Options(TrainerLayout::kMonodepth);
  all.batch_size = 1;
  absl::StatusOr<TrainingExportSummary> mixed =
      ExportForTraining(*client_, all, out_.path() / "mixed");
  EXPECT_EQ(mixed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(mixed.status().message().find("pngs/0 is .png"),
            absl::string_view::npos)
      << mixed.status();
  // One PNG sequence alone is fine (monodepth2 --png), at --batch_size 1.
  TrainingExportOptions pngs = Options(TrainerLayout::kMonodepth, {"pngs"});
  pngs.batch_size = 1;
  absl::StatusOr<TrainingExportSummary> png =
      ExportForTraining(*client_, pngs, out_.path() / "png");
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->image_extension, ".png");
  EXPECT_EQ(png->train_triplets, 1);
  EXPECT_EQ(png->val_triplets, 1);

  EXPECT_EQ(ExportForTraining(
                *client_, Options(TrainerLayout::kDino, {"ghost"}), out_.path())
                .status()
                .code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(ExportForTraining(
                *client_,
                [] {
                  auto o = Options(TrainerLayout::kDino);
                  o.stride = 0;
                  return o;
                }(),
                out_.path())
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  Upload("short", {{0, testing::NoisePng(64, 48, 4)},
                   {2, testing::NoisePng(64, 48, 5)}});
  EXPECT_EQ(
      ExportForTraining(*client_, Options(TrainerLayout::kMonodepth, {"short"}),
                        out_.path() / "short")
          .status()
          .code(),
      absl::StatusCode::kFailedPrecondition);
  TrainingExportOptions no_gpu = Options(TrainerLayout::kDino);
  no_gpu.dino_gpus = 0;
  EXPECT_EQ(ExportForTraining(*client_, no_gpu, out_.path()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// `transeg export` as the CLI runs it: the summary lines on stdout, the
// small-export warning on stderr only, bad batch sizes refused.
TEST_F(TrainingExportTest, ExportCommandWarnsOnStderr) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Upload("blackswan", BlackswanWithGap(data));
  const auto run = [&](std::vector<std::string> args, std::string* out,
                       std::string* err) {
    args.insert(args.end(), {"--server", server_->target(), "--no-progress"});
    ::testing::internal::CaptureStdout();
    ::testing::internal::CaptureStderr();
    const int code = RunExport(args);
    *out = ::testing::internal::GetCapturedStdout();
    *err = ::testing::internal::GetCapturedStderr();
    return code;
  };
  std::string out, err;
  ASSERT_EQ(run({"--for", "dino", (out_.path() / "d8").string()}, &out, &err),
            0)
      << err;
  EXPECT_NE(out.find("exported 11 frames of 1 sequences"), std::string::npos)
      << out;
  EXPECT_NE(out.find("main_dino.py: 0 iterations per epoch at "
                     "--batch_size_per_gpu 64 on 8 GPUs\n"),
            std::string::npos)
      << out;
  EXPECT_EQ(out.find("warning"), std::string::npos) << out;
  EXPECT_EQ(err.rfind("transeg export: warning: 11 frames give main_dino.py 0 "
                      "iterations",
                      0),
            0u)
      << err;
  ASSERT_EQ(run({"--for", "dino", (out_.path() / "d1").string(), "--gpus", "1",
                 "--batch-size", "4"},
                &out, &err),
            0);
  EXPECT_NE(out.find("main_dino.py: 2 iterations per epoch at "
                     "--batch_size_per_gpu 4 on 1 GPUs"),
            std::string::npos)
      << out;
  EXPECT_EQ(err, "");
  // monodepth: 7 triplets are short of 2 x 12; at --batch-size 2 they do.
  EXPECT_EQ(
      run({"--for", "monodepth", (out_.path() / "m").string()}, &out, &err), 1);
  EXPECT_NE(err.find("FAILED_PRECONDITION"), std::string::npos) << err;
  ASSERT_EQ(run({"--for", "monodepth", (out_.path() / "m").string(),
                 "--batch-size", "2", "--val-every", "3"},
                &out, &err),
            0)
      << err;
  EXPECT_NE(out.find(absl::StrFormat("splits/%s: 5 train and 2 val triplets",
                                     kMonodepthSplit)),
            std::string::npos)
      << out;
  EXPECT_EQ(
      run({"--for", "dino", (out_.path() / "x").string(), "--batch-size", "0"},
          &out, &err),
      1);
  EXPECT_NE(err.find("INVALID_ARGUMENT"), std::string::npos) << err;
}

// monodepth2's validation DataLoader drops the incomplete batch and its
// val() fails on an empty one, so the val split never holds fewer than
// --batch_size triplets, and an export too short for a train and a val
// batch is refused saying how many frames it takes.
TEST_F(TrainingExportTest, MonodepthValSplitHoldsAtLeastOneBatch) {
  std::vector<std::pair<int64_t, std::string>> frames;
  for (int i = 0; i < 30; ++i)
    frames.emplace_back(i, testing::NoisePng(32, 24, 100 + i));
  Upload("drive", frames);
  // 28 triplets: 28 / 10 = 2 would be one in ten; 12 (the batch) go to val.
  absl::StatusOr<TrainingExportSummary> summary = ExportForTraining(
      *client_, Options(TrainerLayout::kMonodepth), out_.path() / "drive");
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->val_triplets, kMonodepthBatchSize);
  EXPECT_EQ(summary->train_triplets, 28 - kMonodepthBatchSize);
  const std::filesystem::path split =
      out_.path() / "drive/splits" / kMonodepthSplit;
  const std::string train = ReadText(split / "train_files.txt");
  const std::string val = ReadText(split / "val_files.txt");
  // Each triplet t = 1..28 in exactly one file; val spread over the whole
  // sequence, not bunched at its start.
  std::set<int> seen;
  int first_val = 100;
  int last_val = -1;
  for (const auto& [text, is_val] : {std::pair{train, false}, {val, true}}) {
    std::istringstream lines(text);
    std::string sequence, side;
    int t = 0;
    while (lines >> sequence >> t >> side) {
      EXPECT_EQ(sequence, "drive");
      EXPECT_EQ(side, "l");
      EXPECT_TRUE(seen.insert(t).second) << t;
      if (is_val) {
        first_val = std::min(first_val, t);
        last_val = std::max(last_val, t);
      }
    }
  }
  EXPECT_EQ(seen.size(), 28u);
  EXPECT_EQ(*seen.begin(), 1);
  EXPECT_EQ(*seen.rbegin(), 28);
  EXPECT_LE(first_val, 3);
  EXPECT_EQ(last_val, 28);

  // 25 frames: 23 triplets, one short of a train and a val batch of 12.
  Upload("short-drive", std::vector<std::pair<int64_t, std::string>>(
                            frames.begin(), frames.begin() + 25));
  absl::StatusOr<TrainingExportSummary> refused = ExportForTraining(
      *client_, Options(TrainerLayout::kMonodepth, {"short-drive"}),
      out_.path() / "short");
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  for (const char* part :
       {"this export has 23", "needs at least 24", "26 consecutive frames"}) {
    EXPECT_NE(refused.status().message().find(part), absl::string_view::npos)
        << part << " in " << refused.status();
  }
  EXPECT_FALSE(std::filesystem::exists(out_.path() / "short"));  // Nothing.
}

// main_dino.py's iterations per epoch, counted the way its DataLoader does:
// each of the GPUs' DistributedSampler shards has ceil(frames / gpus)
// samples, cut into whole batches.
TEST(DinoIterationsTest, CountsWholeBatchesPerGpuShard) {
  for (int frames : {0, 1, 63, 64, 504, 505, 512, 1023, 1024, 5000}) {
    for (int gpus : {1, 3, 8}) {
      for (int batch : {1, 16, 64}) {
        int shard = 0;  // Samples of rank 0: indices r, r + gpus, ...
        for (int i = 0; i < (frames + gpus - 1) / gpus * gpus; i += gpus)
          ++shard;
        EXPECT_EQ(DinoIterationsPerEpoch(frames, gpus, batch), shard / batch)
            << frames << " frames, " << gpus << " GPUs, batch " << batch;
      }
    }
  }
  // The documented command's edge: 8 GPUs x 64.
  EXPECT_EQ(DinoIterationsPerEpoch(504, kDinoGpus, kDinoBatchSizePerGpu), 0);
  EXPECT_EQ(DinoIterationsPerEpoch(505, kDinoGpus, kDinoBatchSizePerGpu), 1);
}

v1::CameraIntrinsics Intrinsics(double fx, double fy, double cx, double cy) {
  v1::CameraIntrinsics k;
  k.set_fx(fx);
  k.set_fy(fy);
  k.set_cx(cx);
  k.set_cy(cy);
  return k;
}

// The path of `transeg upload --intrinsics`: the uploader sends them, the
// sequence keeps them, and the monodepth export writes them next to the
// frames; a sequence without them gets no file.
TEST_F(TrainingExportTest, MonodepthExportWritesTheUploadedIntrinsics) {
  const std::filesystem::path frames = out_.path() / "frames";
  std::filesystem::create_directories(frames);
  for (int i = 0; i < 3; ++i) {
    std::ofstream(frames / absl::StrFormat("%03d.png", i), std::ios::binary)
        << testing::NoisePng(64, 48, 10 + i);
  }
  auto upload = [&](const std::string& sequence,
                    std::optional<v1::CameraIntrinsics> intrinsics) {
    absl::StatusOr<std::unique_ptr<FrameSource>> source =
        OpenFrameSource(frames.string());
    EXPECT_TRUE(source.ok()) << source.status();
    UploadOptions options;
    options.sequence_id = sequence;
    options.intrinsics = std::move(intrinsics);
    options.show_progress = false;
    return UploadFrames(*client_, **source, options);
  };
  // Uploaded first without intrinsics, completed with them: every frame is
  // stored, so one is sent again to carry them.
  ASSERT_TRUE(upload("calibrated", std::nullopt).ok());
  const v1::CameraIntrinsics k = Intrinsics(50.5, 51.25, 31.75, 23.5);
  absl::StatusOr<UploadReport> again = upload("calibrated", k);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->frames_sent, 1);
  EXPECT_EQ(again->frames_skipped, 2);
  EXPECT_EQ(again->frames_stored, 0);
  ASSERT_TRUE(again->sequence.has_intrinsics());
  EXPECT_EQ(again->sequence.intrinsics().fx(), 50.5);
  EXPECT_EQ(again->sequence.intrinsics().cy(), 23.5);
  // The same ones again send nothing; others are refused naming both.
  absl::StatusOr<UploadReport> same = upload("calibrated", k);
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_EQ(same->frames_sent, 0);
  absl::StatusOr<UploadReport> other =
      upload("calibrated", Intrinsics(60, 60, 32, 24));
  EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(other.status().message().find("fx=60 fy=60 cx=32 cy=24"),
            absl::string_view::npos)
      << other.status();
  EXPECT_NE(other.status().message().find("fx=50.5 fy=51.25 cx=31.75 cy=23.5"),
            absl::string_view::npos)
      << other.status();
  // Bad values are the server's INVALID_ARGUMENT.
  EXPECT_EQ(upload("bad", Intrinsics(0, 60, 32, 24)).status().code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(upload("plain", std::nullopt).ok());

  // Two sequences of 3 frames: a triplet each, one batch of 1 per split.
  TrainingExportOptions options =
      Options(TrainerLayout::kMonodepth, {"calibrated", "plain"});
  options.batch_size = 1;
  absl::StatusOr<TrainingExportSummary> summary =
      ExportForTraining(*client_, options, out_.path() / "export");
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->sequences_with_intrinsics, 1);
  // cx = 31.75 of 64 is 0.4% off centre: no warning.
  EXPECT_TRUE(summary->warnings.empty());
  EXPECT_FALSE(
      std::filesystem::exists(out_.path() / "export/plain/intrinsics.json"));
  const nlohmann::json json = nlohmann::json::parse(
      ReadText(out_.path() / "export/calibrated/intrinsics.json"));
  EXPECT_EQ(json.at("fx").get<double>(), 50.5);
  EXPECT_EQ(json.at("fy").get<double>(), 51.25);
  EXPECT_EQ(json.at("cx").get<double>(), 31.75);
  EXPECT_EQ(json.at("cy").get<double>(), 23.5);
  EXPECT_EQ(json.at("width").get<int>(), 64);
  EXPECT_EQ(json.at("height").get<int>(), 48);
  // monodepth2's self.K for these values, worked out by hand: fx/w =
  // 50.5/64, cx/w = 31.75/64, fy/h = 51.25/48, cy/h = 23.5/48. Every entry is
  // a short binary fraction or the division's nearest double, so 4 ulps
  // (EXPECT_DOUBLE_EQ) is ample.
  const double expected[4][4] = {{0.7890625, 0, 0.49609375, 0},
                                 {0, 51.25 / 48, 23.5 / 48, 0},
                                 {0, 0, 1, 0},
                                 {0, 0, 0, 1}};
  const nlohmann::json& kn = json.at("K_normalized");
  ASSERT_EQ(kn.size(), 4u);
  for (int r = 0; r < 4; ++r) {
    ASSERT_EQ(kn[r].size(), 4u);
    for (int c = 0; c < 4; ++c) {
      EXPECT_DOUBLE_EQ(kn[r][c].get<double>(), expected[r][c])
          << "K_normalized[" << r << "][" << c << "]";
    }
  }

  // cx = 40 of 64 is 12.5% off centre: monodepth2's flip would misplace the
  // principal point, so the export warns, naming the sequence.
  ASSERT_TRUE(upload("offcentre", Intrinsics(50, 50, 40, 24)).ok());
  options.sequences = {"calibrated", "offcentre"};
  absl::StatusOr<TrainingExportSummary> off =
      ExportForTraining(*client_, options, out_.path() / "off");
  ASSERT_TRUE(off.ok()) << off.status();
  ASSERT_EQ(off->warnings.size(), 1u);
  EXPECT_NE(off->warnings[0].find("sequence offcentre: cx = 40 px is 12.5%"),
            std::string::npos)
      << off->warnings[0];
}

}  // namespace
}  // namespace transeg::client
