#include "client/training_export.h"

#include <fstream>
#include <sstream>
#include <string>

#include "client/embedded_server.h"
#include "core/io/image.h"
#include "core/util/sha256.h"
#include "gtest/gtest.h"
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

}  // namespace
}  // namespace transeg::client
