// Several transeg-server processes over one real PostgreSQL and one real
// S3-compatible bucket (OpenStack Swift): what one replica stores the others
// serve, an interrupted upload resumes through another, a job whose replica
// is SIGKILLed finishes elsewhere with every result once, a client follows
// a job from another replica, and PostgreSQL or the object store going
// down answer UNAVAILABLE with nothing half-stored (docs/jobs.md,
// docs/deploy.md "Beyond one replica").
#include <signal.h>

#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "client/rpc/client.h"
#include "core/io/file.h"
#include "core/store/postgres_connection.h"
#include "core/store/s3_blob_store.h"
#include "core/util/status_macros.h"
#include "gtest/gtest.h"
#include "tests/crash/child_process.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/swift_server.h"
#include "tests/testing/test_images.h"

namespace transeg::crash {
namespace {

namespace fs = std::filesystem;

constexpr char kBucket[] = "transeg-replicas";

class ReplicasTest : public ::testing::Test {
 protected:
  // One object store for the binary, started from the main thread (the
  // servers die with the thread that started them).
  static void SetUpTestSuite() {
    if (!testing::SwiftServer::MissingPrerequisite().empty()) return;
    swift_dir_ = new testing::ScopedTempDir();
    absl::StatusOr<std::unique_ptr<testing::SwiftServer>> swift =
        testing::SwiftServer::Start(swift_dir_->path());
    ASSERT_TRUE(swift.ok()) << swift.status();
    swift_ = swift->release();
    ASSERT_TRUE(store::S3BlobStore::CreateBucket(S3()).ok());
  }
  static void TearDownTestSuite() {
    delete swift_;
    swift_ = nullptr;
    delete swift_dir_;
  }

  static store::S3Options S3() {
    store::S3Options options;
    options.endpoint = swift_->endpoint();
    options.bucket = kBucket;
    options.region = testing::SwiftServer::kRegion;
    options.access_key_id = testing::SwiftServer::kAccessKeyId;
    options.secret_access_key = testing::SwiftServer::kSecretAccessKey;
    return options;
  }

  void SetUp() override {
    TRANSEG_REQUIRE_SWIFT();
    TRANSEG_REQUIRE_POSTGRES(postgres);
    ASSERT_NE(swift_, nullptr);
    postgres_ = postgres;
    absl::StatusOr<std::string> db = postgres->CreateDatabase();
    ASSERT_TRUE(db.ok()) << db.status();
    conninfo_ = *db;
    // The replicas get the URI without its password, and the password
    // through PGPASSWORD, as a deployment passes it (docs/deploy.md).
    store_uri_ = absl::StrReplaceAll(
        conninfo_, {{absl::StrCat(":", postgres->password(), "@"), "@"}});
    prefix_ = ::testing::UnitTest::GetInstance()->current_test_info()->name();
  }

  // Starts replica `name` (running up to `workers` jobs at once).
  std::unique_ptr<ServerProcess> StartReplica(const std::string& name,
                                              int workers) {
    ServerProcess::Options options;
    options.binary = TRANSEG_SERVER_BINARY;
    options.data_dir = dir_.path() / name / "unused";
    options.socket = dir_.path() / (name + ".sock");
    options.log = dir_.path() / (name + ".log");
    options.services = "labelling,segmentation";
    options.flags = {
        absl::StrCat("--store=", store_uri_),
        absl::StrCat("--blobs=s3://", kBucket, "/", prefix_),
        absl::StrCat("--s3_endpoint=", swift_->endpoint()),
        absl::StrCat("--s3_region=", testing::SwiftServer::kRegion),
        absl::StrCat("--replica_id=", name),
        absl::StrCat("--job_workers=", workers),
        "--job_lease_seconds=2",
        "--shutdown_grace_seconds=2"};
    options.environment = {
        absl::StrCat("PGPASSWORD=", postgres_->password()),
        absl::StrCat("AWS_ACCESS_KEY_ID=", testing::SwiftServer::kAccessKeyId),
        absl::StrCat("AWS_SECRET_ACCESS_KEY=",
                     testing::SwiftServer::kSecretAccessKey)};
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(options);
    EXPECT_TRUE(server.ok()) << server.status() << Logs();
    return server.ok() ? *std::move(server) : nullptr;
  }

  std::string Logs() const {
    std::string out;
    for (const auto& entry : fs::directory_iterator(dir_.path())) {
      if (entry.path().extension() != ".log") continue;
      absl::StatusOr<std::string> text = io::ReadFileBytes(entry.path());
      absl::StrAppend(&out, "\n--- ", entry.path().filename().string(), ":\n",
                      text.ok() ? *text : text.status().ToString());
    }
    return out;
  }

  // Uploads frames [begin, end) of `sequence` (64x48 noise JPEGs) through
  // `client` in one stream.
  static absl::StatusOr<v1::UploadSummary> Upload(client::Client& client,
                                                  const std::string& sequence,
                                                  int begin, int end) {
    std::unique_ptr<client::Client::UploadStream> upload = client.StartUpload();
    for (int i = begin; i < end; ++i) {
      if (!upload->Write(
              server::MakeFrame(sequence, i, testing::NoiseJpeg(64, 48, i)))) {
        break;
      }
    }
    return upload->Finish();
  }

  // One row of the job table, read directly (the test's view of who runs
  // what).
  absl::StatusOr<std::pair<std::string, int64_t>> JobOwner(
      const std::string& id) {
    TRANSEG_ASSIGN_OR_RETURN(store::PgConninfo info,
                             store::PgConninfo::Parse(conninfo_));
    TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<store::PgConnection> conn,
                             store::PgConnection::Open(info, 10));
    TRANSEG_ASSIGN_OR_RETURN(
        store::PgResult r,
        conn->Exec("SELECT owner, attempts FROM jobs WHERE id = $1", {id}));
    if (r.rows() != 1) return absl::NotFoundError(id);
    return std::make_pair(r.Text(0, 0), r.Int(0, 1));
  }

  // Uploads the first `frames` frames of DAVIS blackswan with the
  // annotation of frame 0.
  void UploadBlackswan(client::Client& client, const fs::path& data,
                       int frames) {
    const fs::path dir = data / "davis2016/JPEGImages/480p/blackswan";
    std::unique_ptr<client::Client::UploadStream> upload = client.StartUpload();
    for (int i = 0; i < frames; ++i) {
      absl::StatusOr<std::string> bytes =
          io::ReadFileBytes(dir / absl::StrFormat("%05d.jpg", i));
      ASSERT_TRUE(bytes.ok()) << bytes.status();
      ASSERT_TRUE(
          upload->Write(server::MakeFrame("blackswan", i, *std::move(bytes))));
    }
    ASSERT_TRUE(upload->Finish().ok()) << Logs();
    absl::StatusOr<std::string> mask = io::ReadFileBytes(
        data / "davis2016/Annotations/480p/blackswan/00000.png");
    ASSERT_TRUE(mask.ok()) << mask.status();
    std::unique_ptr<client::Client::MaskStream> masks =
        client.StartSubmitMasks();
    v1::Mask keyframe;
    keyframe.set_sequence_id("blackswan");
    keyframe.set_index(0);
    keyframe.set_ontology("davis");
    keyframe.set_annotator("replicas-test");
    keyframe.mutable_labels()->set_width(854);
    keyframe.mutable_labels()->set_height(480);
    keyframe.mutable_labels()->set_png(*mask);
    ASSERT_TRUE(masks->Write(keyframe));
    ASSERT_TRUE(masks->Finish().ok()) << Logs();
  }

  static testing::ScopedTempDir* swift_dir_;
  static testing::SwiftServer* swift_;
  testing::PostgresServer* postgres_ = nullptr;
  testing::ScopedTempDir dir_;
  std::string conninfo_;
  std::string store_uri_;
  std::string prefix_;
};

testing::ScopedTempDir* ReplicasTest::swift_dir_ = nullptr;
testing::SwiftServer* ReplicasTest::swift_ = nullptr;

TEST_F(ReplicasTest, WhatOneStoresEveryReplicaServes) {
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 1);
  std::unique_ptr<ServerProcess> r2 = StartReplica("r2", 1);
  std::unique_ptr<ServerProcess> r3 = StartReplica("r3", 1);
  ASSERT_TRUE(r1 && r2 && r3);
  auto c1 = client::Client::Connect(r1->target());
  auto c2 = client::Client::Connect(r2->target());
  auto c3 = client::Client::Connect(r3->target());
  absl::StatusOr<v1::UploadSummary> summary = Upload(*c1, "drive", 0, 10);
  ASSERT_TRUE(summary.ok()) << summary.status() << Logs();
  EXPECT_EQ(summary->frames_stored(), 10);

  absl::StatusOr<std::vector<v1::SequenceInfo>> listed = c2->ListSequences();
  ASSERT_TRUE(listed.ok()) << listed.status();
  ASSERT_EQ(listed->size(), 1u);
  EXPECT_EQ((*listed)[0].frame_count(), 10);
  v1::GetFramesRequest request;
  request.set_sequence_id("drive");
  int seen = 0;
  ASSERT_TRUE(c3->GetFrames(request, [&](v1::Frame& frame) {
                  EXPECT_EQ(frame.image(),
                            testing::NoiseJpeg(64, 48, frame.index()));
                  ++seen;
                  return true;
                }).ok());
  EXPECT_EQ(seen, 10);
  // Each replica says who it is.
  std::set<std::string> replicas;
  for (client::Client* c : {c1.get(), c2.get(), c3.get()}) {
    absl::StatusOr<v1::ModelList> models = c->ListModels();
    ASSERT_TRUE(models.ok()) << models.status();
    replicas.insert(models->replica());
  }
  EXPECT_EQ(replicas, (std::set<std::string>{"r1", "r2", "r3"}));
}

TEST_F(ReplicasTest, AnUploadCutOffOnOneResumesThroughAnother) {
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 0);
  std::unique_ptr<ServerProcess> r2 = StartReplica("r2", 0);
  ASSERT_TRUE(r1 && r2);
  auto c1 = client::Client::Connect(r1->target());
  auto c2 = client::Client::Connect(r2->target());
  std::unique_ptr<client::Client::UploadStream> upload = c1->StartUpload();
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(upload->Write(
        server::MakeFrame("cut", i, testing::NoiseJpeg(64, 48, i))));
  }
  // Some of them are stored (visible through the other replica).
  for (int i = 0; i < 500; ++i) {
    absl::StatusOr<v1::SequenceInfo> info = c2->GetSequence("cut");
    if (info.ok() && info->frame_count() >= 3) break;
    absl::SleepFor(absl::Milliseconds(10));
  }
  r1->Kill();
  EXPECT_FALSE(upload->Finish().ok());
  absl::StatusOr<v1::SequenceInfo> partial = c2->GetSequence("cut");
  ASSERT_TRUE(partial.ok()) << partial.status();
  EXPECT_GE(partial->frame_count(), 3);
  // The robot sends the whole drive again to the other replica: what was
  // stored is acknowledged as present, the rest is stored.
  absl::StatusOr<v1::UploadSummary> resumed = Upload(*c2, "cut", 0, 20);
  ASSERT_TRUE(resumed.ok()) << resumed.status() << Logs();
  EXPECT_EQ(resumed->frames_stored() + resumed->frames_already_present(), 20);
  EXPECT_EQ(resumed->frames_already_present(), partial->frame_count());
  EXPECT_EQ(c2->GetSequence("cut")->frame_count(), 20);
}

// r1 and r2 run jobs, r3 only serves: a Propagate through r3 is run by r1
// or r2; SIGKILLing that one lets the other take it over once its lease
// ran out, and r3's stream delivers every frame exactly once, in order.
TEST_F(ReplicasTest, AJobWhoseReplicaDiesFinishesElsewhere) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  constexpr int kFrames = 24;
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 1);
  std::unique_ptr<ServerProcess> r2 = StartReplica("r2", 1);
  std::unique_ptr<ServerProcess> r3 = StartReplica("r3", 0);
  ASSERT_TRUE(r1 && r2 && r3);
  auto c3 = client::Client::Connect(r3->target());
  ASSERT_NO_FATAL_FAILURE(UploadBlackswan(*c3, data, kFrames));

  v1::PropagateRequest request;
  request.set_sequence_id("blackswan");
  std::vector<int64_t> indices;
  std::string job_id, killed;
  const absl::Status status =
      c3->Propagate(request, [&](v1::FrameSegmentation& result) {
        indices.push_back(result.index());
        if (indices.size() == 2) {
          job_id = result.job_id();
          absl::StatusOr<std::pair<std::string, int64_t>> owner =
              JobOwner(job_id);
          EXPECT_TRUE(owner.ok()) << owner.status();
          if (owner.ok()) {
            killed = owner->first;
            (killed == "r1" ? r1 : r2)->Kill();
          }
        }
        return true;
      });
  ASSERT_TRUE(status.ok()) << status << Logs();
  ASSERT_FALSE(killed.empty());
  std::vector<int64_t> expected(kFrames);
  for (int i = 0; i < kFrames; ++i) expected[i] = i;
  EXPECT_EQ(indices, expected);
  absl::StatusOr<std::pair<std::string, int64_t>> owner = JobOwner(job_id);
  ASSERT_TRUE(owner.ok()) << owner.status();
  EXPECT_NE(owner->first, killed);
  EXPECT_EQ(owner->second, 2) << "claimed once, taken over once";
  // Every prediction is stored, served by the replica that ran nothing.
  v1::GetSegmentationRequest stored;
  stored.set_sequence_id("blackswan");
  int predictions = 0;
  ASSERT_TRUE(c3->GetSegmentation(stored, [&](v1::FrameSegmentation&) {
                  ++predictions;
                  return true;
                }).ok());
  EXPECT_EQ(predictions, kFrames);
}

// A client whose replica went away follows the same job on another one,
// from the result it had reached.
TEST_F(ReplicasTest, AClientFollowsItsJobOnAnotherReplica) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  constexpr int kFrames = 16;
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 0);
  std::unique_ptr<ServerProcess> r2 = StartReplica("r2", 1);
  ASSERT_TRUE(r1 && r2);
  client::ClientOptions no_retry;
  no_retry.job_reconnects = 0;
  auto c1 = client::Client::Connect(r1->target(), no_retry);
  auto c2 = client::Client::Connect(r2->target());
  ASSERT_NO_FATAL_FAILURE(UploadBlackswan(*c1, data, kFrames));

  v1::PropagateRequest request;
  request.set_sequence_id("blackswan");
  std::string job_id;
  int64_t received = 0;
  const absl::Status cut =
      c1->Propagate(request, [&](v1::FrameSegmentation& result) {
        job_id = result.job_id();
        if (++received == 3) r1->Kill();
        return true;
      });
  EXPECT_EQ(cut.code(), absl::StatusCode::kUnavailable) << cut;
  ASSERT_FALSE(job_id.empty());

  v1::PropagateRequest follow;
  follow.set_follow_job(job_id);
  follow.set_follow_from(received);
  std::vector<int64_t> rest;
  const absl::Status status =
      c2->Propagate(follow, [&](v1::FrameSegmentation& result) {
        EXPECT_EQ(result.job_id(), job_id);
        rest.push_back(result.index());
        return true;
      });
  ASSERT_TRUE(status.ok()) << status << Logs();
  ASSERT_EQ(rest.size(), static_cast<size_t>(kFrames - received));
  for (size_t i = 0; i < rest.size(); ++i) {
    EXPECT_EQ(rest[i], received + static_cast<int64_t>(i));
  }
  // A follow request that also asks for new work is refused.
  follow.set_sequence_id("blackswan");
  EXPECT_EQ(
      c2->Propagate(follow, [](v1::FrameSegmentation&) { return true; }).code(),
      absl::StatusCode::kInvalidArgument);
  v1::PropagateRequest unknown;
  unknown.set_follow_job("no-such-job");
  EXPECT_EQ(c2->Propagate(unknown, [](v1::FrameSegmentation&) { return true; })
                .code(),
            absl::StatusCode::kNotFound);
}

// PostgreSQL going away: uploads fail UNAVAILABLE naming it; once it is
// back the same replica (not restarted) stores again.
TEST_F(ReplicasTest, PostgresRestartIsUnavailableThenResumes) {
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 0);
  ASSERT_TRUE(r1);
  auto c1 = client::Client::Connect(r1->target());
  ASSERT_TRUE(Upload(*c1, "pg", 0, 5).ok()) << Logs();
  ASSERT_TRUE(postgres_->Stop().ok());
  absl::StatusOr<v1::UploadSummary> down = Upload(*c1, "pg", 5, 10);
  EXPECT_EQ(down.status().code(), absl::StatusCode::kUnavailable)
      << down.status();
  EXPECT_TRUE(absl::StrContains(down.status().message(), "127.0.0.1"))
      << down.status();
  EXPECT_FALSE(
      absl::StrContains(down.status().message(), postgres_->password()));
  ASSERT_TRUE(postgres_->Restart().ok());
  absl::StatusOr<v1::UploadSummary> resumed = Upload(*c1, "pg", 0, 10);
  ASSERT_TRUE(resumed.ok()) << resumed.status() << Logs();
  EXPECT_EQ(c1->GetSequence("pg")->frame_count(), 10);
}

// The object store going away: the frame is refused UNAVAILABLE naming the
// store and no row names a missing blob; once it is back uploads go on.
TEST_F(ReplicasTest, ObjectStoreDownStoresNothingHalfway) {
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 0);
  ASSERT_TRUE(r1);
  auto c1 = client::Client::Connect(r1->target());
  ASSERT_TRUE(Upload(*c1, "s3", 0, 3).ok()) << Logs();
  swift_->Stop();
  absl::StatusOr<v1::UploadSummary> down = Upload(*c1, "s3", 3, 4);
  const absl::Status restarted = swift_->Restart();
  ASSERT_TRUE(restarted.ok()) << restarted;
  EXPECT_EQ(down.status().code(), absl::StatusCode::kUnavailable)
      << down.status();
  EXPECT_TRUE(absl::StrContains(down.status().message(), swift_->endpoint()))
      << down.status();
  EXPECT_FALSE(absl::StrContains(down.status().message(),
                                 testing::SwiftServer::kSecretAccessKey));
  EXPECT_EQ(c1->GetSequence("s3")->frame_count(), 3);
  ASSERT_TRUE(Upload(*c1, "s3", 3, 6).ok()) << Logs();
  EXPECT_EQ(c1->GetSequence("s3")->frame_count(), 6);
}

// Moving an embedded store into PostgreSQL + the bucket, then serving it.
TEST_F(ReplicasTest, MigrateStoreMovesAnEmbeddedStoreIn) {
  const fs::path embedded = dir_.path() / "embedded";
  {
    ServerProcess::Options options;
    options.binary = TRANSEG_SERVER_BINARY;
    options.data_dir = embedded;
    options.socket = dir_.path() / "embedded.sock";
    options.log = dir_.path() / "embedded.log";
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    auto client = client::Client::Connect((*server)->target());
    ASSERT_TRUE(Upload(*client, "old", 0, 8).ok());
  }
  const std::vector<std::string> migrate = {
      TRANSEG_SERVER_BINARY,
      absl::StrCat("--migrate_store=sqlite:", embedded.string()),
      absl::StrCat("--store=", conninfo_),
      absl::StrCat("--blobs=s3://", kBucket, "/", prefix_),
      absl::StrCat("--s3_endpoint=", swift_->endpoint()),
      absl::StrCat("--s3_credentials_file=",
                   (dir_.path() / "credentials").string())};
  ASSERT_TRUE(io::WriteFileBytes(
                  dir_.path() / "credentials",
                  absl::StrCat("[default]\naws_access_key_id = ",
                               testing::SwiftServer::kAccessKeyId,
                               "\naws_secret_access_key = ",
                               testing::SwiftServer::kSecretAccessKey, "\n"))
                  .ok());
  for (int run = 0; run < 2; ++run) {  // The second run finds it all there.
    absl::StatusOr<int> code = RunToCompletion(
        migrate, dir_.path() / "migrate.log", absl::Seconds(60));
    ASSERT_TRUE(code.ok()) << code.status();
    ASSERT_EQ(*code, 0) << Logs();
  }
  absl::StatusOr<std::string> log =
      io::ReadFileBytes(dir_.path() / "migrate.log");
  ASSERT_TRUE(log.ok());
  EXPECT_TRUE(absl::StrContains(*log, "8 frames and 0 masks new"));
  EXPECT_TRUE(absl::StrContains(*log, "0 frames and 0 masks new"));
  EXPECT_FALSE(absl::StrContains(*log, postgres_->password()));
  std::unique_ptr<ServerProcess> r1 = StartReplica("r1", 0);
  ASSERT_TRUE(r1);
  auto c1 = client::Client::Connect(r1->target());
  EXPECT_EQ(c1->GetSequence("old")->frame_count(), 8);
}

}  // namespace
}  // namespace transeg::crash
