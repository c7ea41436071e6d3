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
#include "client/client.h"
#include "client/commands.h"
#include "core/io/image.h"
#include "core/store/sqlite_store.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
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

  // Uploads the first `count` blackswan frames through a server on
  // 127.0.0.1:0, which stays up for remote commands.
  void StartAndUpload(const fs::path& data, int count) {
    server::ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = store_dir();
    auto server = server::Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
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
  EXPECT_EQ(manifest["strategy"], "diversity");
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
  EXPECT_EQ(manifest["picks"][0]["index"], 0);  // First stored frame.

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
                      "1", "--strategy", "uncertainty", "--lambda", "30",
                      "--out", round1.string(), "--data-dir",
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
}

}  // namespace
}  // namespace transeg::client
