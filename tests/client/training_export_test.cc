#include "client/training_export.h"

#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#include "absl/strings/str_format.h"
#include "client/embedded_server.h"
#include "client/frame_source.h"
#include "client/uploader.h"
#include "core/io/image.h"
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
  // Byte for byte as uploaded.
  EXPECT_EQ(ReadText(out_.path() / "all/transeg/blackswan_000006.jpg"),
            frames[5].second);

  absl::StatusOr<TrainingExportSummary> strided = ExportForTraining(
      *client_,
      [] {
        auto o = Options(TrainerLayout::kDino);
        o.stride = 3;
        return o;
      }(),
      out_.path() / "strided");
  ASSERT_TRUE(strided.ok()) << strided.status();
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
  // and 11 the ends); every third of them goes to val.
  EXPECT_EQ(summary->train_triplets, 5);
  EXPECT_EQ(summary->val_triplets, 2);
  EXPECT_EQ(ReadText(out_.path() / "splits/transeg/train_files.txt"),
            "blackswan 1 l\nblackswan 2 l\nblackswan 7 l\nblackswan 8 l\n"
            "blackswan 10 l\n");
  EXPECT_EQ(ReadText(out_.path() / "splits/transeg/val_files.txt"),
            "blackswan 3 l\nblackswan 9 l\n");
}

TEST_F(TrainingExportTest, RefusesWhatTheTrainersCannotRead) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Upload("blackswan", BlackswanWithGap(data));
  Upload("pngs", {{0, testing::NoisePng(64, 48, 1)},
                  {1, testing::NoisePng(64, 48, 2)},
                  {2, testing::NoisePng(64, 48, 3)}});
  absl::StatusOr<TrainingExportSummary> mixed = ExportForTraining(
      *client_, Options(TrainerLayout::kMonodepth), out_.path() / "mixed");
  EXPECT_EQ(mixed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(mixed.status().message().find("pngs/0 is .png"),
            absl::string_view::npos)
      << mixed.status();
  // One PNG sequence alone is fine (monodepth2 --png).
  absl::StatusOr<TrainingExportSummary> png =
      ExportForTraining(*client_, Options(TrainerLayout::kMonodepth, {"pngs"}),
                        out_.path() / "png");
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->image_extension, ".png");
  EXPECT_EQ(png->train_triplets, 1);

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

  absl::StatusOr<TrainingExportSummary> summary = ExportForTraining(
      *client_, Options(TrainerLayout::kMonodepth, {"calibrated", "plain"}),
      out_.path() / "export");
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->sequences_with_intrinsics, 1);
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
}

}  // namespace
}  // namespace transeg::client
