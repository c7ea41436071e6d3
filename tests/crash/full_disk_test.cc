// A full disk (issue 8, docs/reliability.md): the data directory lives on a
// small tmpfs, so writes fail with the kernel's real ENOSPC. Uploads must
// then fail with RESOURCE_EXHAUSTED naming the data directory, never
// acknowledge what is not durable, and leave a store that reopens with every
// earlier frame intact and takes the rest once there is room again.
//
// Mounting needs CAP_SYS_ADMIN (root, as in the CI container); without it
// the tests skip and say so.
#include <sqlite3.h>
#include <sys/mount.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/io/frame_source.h"
#include "client/rpc/client.h"
#include "client/rpc/uploader.h"
#include "core/io/file.h"
#include "core/store/sqlite_store.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::crash {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kDiskBytes = int64_t{2} << 20;

class FullDiskTest : public ::testing::Test {
 protected:
  void SetUp() override {
    disk_ = work_.path() / "disk";
    std::filesystem::create_directories(disk_);
    if (::mount("tmpfs", disk_.c_str(), "tmpfs", 0,
                absl::StrCat("size=", kDiskBytes).c_str()) != 0) {
      GTEST_SKIP() << "cannot mount a " << kDiskBytes << "-byte tmpfs at "
                   << disk_ << " (" << std::strerror(errno)
                   << "): the full-disk tests need CAP_SYS_ADMIN";
    }
    mounted_ = true;
    data_dir_ = disk_ / "store";
  }

  void TearDown() override {
    if (mounted_) ::umount2(disk_.c_str(), MNT_DETACH);
  }

  // Gives the file system `bytes` of capacity (tmpfs resizes in place).
  void Resize(int64_t bytes) {
    ASSERT_EQ(::mount("tmpfs", disk_.c_str(), "tmpfs", MS_REMOUNT,
                      absl::StrCat("size=", bytes).c_str()),
              0)
        << std::strerror(errno);
  }

  // Writes a file until the disk refuses more; returns its path.
  std::filesystem::path FillDisk() {
    const std::filesystem::path filler = disk_ / "filler";
    std::ofstream out(filler, std::ios::binary);
    const std::string block(4096, 'x');
    for (int i = 0; i < (kDiskBytes / 4096) + 16 && out; ++i) {
      out.write(block.data(), block.size());
      out.flush();
    }
    return filler;
  }

  testing::ScopedTempDir work_;
  std::filesystem::path disk_;
  std::filesystem::path data_dir_;
  bool mounted_ = false;
};

TEST_F(FullDiskTest, UploadGetsResourceExhaustedThenResumesWhenThereIsRoom) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::filesystem::path frames = data / "davis2016/JPEGImages/480p/cows";
  server::ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = "";
  options.data_dir = data_dir_;
  options.enable_segmentation = false;
  client::UploadOptions upload;
  upload.sequence_id = "cows";
  upload.show_progress = false;

  // 104 frames (10.8 MB) onto 2 MiB.
  int64_t stored = 0;
  {
    absl::StatusOr<std::unique_ptr<server::Server>> server =
        server::Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    std::unique_ptr<client::Client> client =
        client::Client::Connect((*server)->target());
    absl::StatusOr<std::unique_ptr<client::FrameSource>> source =
        client::OpenFrameSource(frames);
    ASSERT_TRUE(source.ok()) << source.status();
    absl::StatusOr<client::UploadReport> report =
        client::UploadFrames(*client, **source, upload);
    ASSERT_EQ(report.status().code(), absl::StatusCode::kResourceExhausted)
        << report.status();
    EXPECT_THAT(report.status().message(), HasSubstr(data_dir_.string()));
    std::printf("full disk: %s\n", report.status().ToString().c_str());
    absl::StatusOr<v1::SequenceInfo> info = client->GetSequence("cows");
    ASSERT_TRUE(info.ok()) << info.status();
    stored = info->frame_count();
    EXPECT_GT(stored, 0);
    EXPECT_LT(stored, 104);
  }

  // The store reopens; every frame it lists is the one sent, byte for byte.
  {
    absl::StatusOr<std::unique_ptr<store::Store>> store =
        store::OpenSqliteStore({.data_dir = data_dir_});
    ASSERT_TRUE(store.ok()) << store.status();
    absl::StatusOr<std::vector<store::FrameRecord>> records =
        (*store)->ListFrames("cows", 0, std::numeric_limits<int64_t>::max());
    ASSERT_TRUE(records.ok()) << records.status();
    ASSERT_EQ(static_cast<int64_t>(records->size()), stored);
    for (const store::FrameRecord& record : *records) {
      absl::StatusOr<std::string> bytes =
          (*store)->ReadFrame("cows", record.index);
      ASSERT_TRUE(bytes.ok()) << bytes.status();
      absl::StatusOr<std::string> sent =
          io::ReadFileBytes(frames / absl::StrFormat("%05d.jpg", record.index));
      ASSERT_TRUE(sent.ok());
      EXPECT_TRUE(*bytes == *sent) << "frame " << record.index;
    }
  }

  // With room again, the same upload resumes and completes.
  Resize(int64_t{64} << 20);
  absl::StatusOr<std::unique_ptr<server::Server>> server =
      server::Server::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  std::unique_ptr<client::Client> client =
      client::Client::Connect((*server)->target());
  absl::StatusOr<std::unique_ptr<client::FrameSource>> source =
      client::OpenFrameSource(frames);
  ASSERT_TRUE(source.ok());
  absl::StatusOr<client::UploadReport> report =
      client::UploadFrames(*client, **source, upload);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->frames_skipped, stored);
  EXPECT_EQ(report->sequence.frame_count(), 104);
}

// The database's own writes failing (SQLITE_FULL) map the same way: the
// frame's blob is already stored (same bytes as an earlier frame), so the
// only write left is the row, into a disk with no byte free. A mask's new
// blob fails like a frame's.
TEST_F(FullDiskTest, DatabaseAndMaskWritesOnAFullDiskAreResourceExhausted) {
  const std::string png = testing::NoisePng(64, 48, 7);
  absl::StatusOr<std::unique_ptr<store::Store>> store =
      store::OpenSqliteStore({.data_dir = data_dir_});
  ASSERT_TRUE(store.ok()) << store.status();
  store::FrameUpload frame;
  frame.sequence_id = "s0";
  frame.index = 0;
  frame.encoded = png;
  ASSERT_TRUE((*store)->PutFrame(frame).ok());

  const std::filesystem::path filler = FillDisk();
  std::vector<std::string> acknowledged = {"s0"};
  absl::Status failure;
  for (int i = 1; i < 5000 && failure.ok(); ++i) {
    frame.sequence_id = absl::StrCat("s", i);
    absl::StatusOr<store::PutOutcome> put = (*store)->PutFrame(frame);
    if (put.ok()) {
      acknowledged.push_back(frame.sequence_id);
    } else {
      failure = put.status();
    }
  }
  ASSERT_EQ(failure.code(), absl::StatusCode::kResourceExhausted) << failure;
  EXPECT_THAT(failure.message(), HasSubstr(data_dir_.string()));
  std::printf("database full after %zu rows: %s\n", acknowledged.size(),
              failure.ToString().c_str());

  // A mask's blob cannot be written either: the same code.
  store::MaskUpload mask;
  mask.sequence_id = "s0";
  mask.index = 0;
  mask.png = testing::GreyPng(64, 48, 1);
  mask.ontology = "davis";
  absl::StatusOr<store::MaskOutcome> put_mask = (*store)->PutMask(mask);
  EXPECT_EQ(put_mask.status().code(), absl::StatusCode::kResourceExhausted)
      << put_mask.status();
  EXPECT_THAT(put_mask.status().message(), HasSubstr(data_dir_.string()));

  // Room again: the same store takes the frame that failed.
  std::filesystem::remove(filler);
  ASSERT_TRUE((*store)->PutFrame(frame).ok());
  acknowledged.push_back(frame.sequence_id);
  store->reset();

  // Reopened: every acknowledged frame is there and the database is sound.
  store = store::OpenSqliteStore({.data_dir = data_dir_});
  ASSERT_TRUE(store.ok()) << store.status();
  for (const std::string& id : acknowledged) {
    absl::StatusOr<std::string> bytes = (*store)->ReadFrame(id, 0);
    ASSERT_TRUE(bytes.ok()) << id << ": " << bytes.status();
    EXPECT_TRUE(*bytes == png) << id;
  }
  store->reset();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((data_dir_ / "transeg.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* check = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &check, nullptr),
      SQLITE_OK);
  ASSERT_EQ(sqlite3_step(check), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(check, 0)),
               "ok");
  sqlite3_finalize(check);
  sqlite3_close(db);
}

}  // namespace
}  // namespace transeg::crash
