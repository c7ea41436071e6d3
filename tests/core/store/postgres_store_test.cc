// The PostgreSQL store's own tests, against a real server
// (postgres_server.h): its schema versions and their upgrades, opens racing
// on one database, a server stopped, restarted or killed under a store, a
// full disk, and messages that never hold the password. What every Store
// does is checked by store_conformance_test.cc, PostgreSQL included.
#include "core/store/postgres_store.h"

#include <sys/mount.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <latch>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_connection.h"
#include "core/store/postgres_schema.h"
#include "gtest/gtest.h"
#include "tests/core/store/store_test_data.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/sample_data.h"

namespace transeg::store {
namespace {

using ::transeg::testing::PostgresServer;

bool Contains(absl::string_view haystack, absl::string_view needle) {
  return haystack.find(needle) != absl::string_view::npos;
}

// A blob store whose Put fails as an unreachable bucket's would.
class UnreachableBlobStore final : public BlobStore {
 public:
  absl::StatusOr<std::string> Put(std::string_view) override {
    return absl::UnavailableError("bucket unreachable");
  }
  absl::StatusOr<std::string> Get(const std::string& digest) const override {
    return absl::NotFoundError(digest);
  }
  std::string Location() const override { return "nowhere"; }
};

class PostgresStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    TRANSEG_REQUIRE_POSTGRES(server);
    server_ = server;
    absl::StatusOr<std::string> db = server_->CreateDatabase();
    ASSERT_TRUE(db.ok()) << db.status();
    conninfo_ = *db;
    absl::StatusOr<PgConninfo> info = PgConninfo::Parse(conninfo_);
    ASSERT_TRUE(info.ok()) << info.status();
    where_ = info->where();
    absl::StatusOr<std::unique_ptr<FileBlobStore>> blobs =
        FileBlobStore::Open(blob_dir_.path() / "blobs");
    ASSERT_TRUE(blobs.ok()) << blobs.status();
    blobs_ = *std::move(blobs);
  }

  absl::StatusOr<std::unique_ptr<Store>> Open(int pool_size = 4) {
    return OpenPostgresStore(
        {.conninfo = conninfo_, .blobs = blobs_, .pool_size = pool_size});
  }

  // A plain connection to the test database, for what no Store does.
  std::unique_ptr<PgConnection> Connect() {
    absl::StatusOr<PgConninfo> info = PgConninfo::Parse(conninfo_);
    EXPECT_TRUE(info.ok()) << info.status();
    absl::StatusOr<std::unique_ptr<PgConnection>> conn =
        PgConnection::Open(*info, 5);
    EXPECT_TRUE(conn.ok()) << conn.status();
    return conn.ok() ? *std::move(conn) : nullptr;
  }

  // An error a client may see: it names the database, never the password.
  void ExpectSafeMessage(const absl::Status& status) {
    EXPECT_TRUE(Contains(status.message(), where_)) << status;
    EXPECT_FALSE(Contains(status.message(), server_->password())) << status;
  }

  PostgresServer* server_ = nullptr;
  std::string conninfo_;
  std::string where_;
  testing::ScopedTempDir blob_dir_;
  std::shared_ptr<BlobStore> blobs_;
};

TEST_F(PostgresStoreTest, OpenRejectsBadOptions) {
  EXPECT_EQ(
      OpenPostgresStore({.conninfo = "", .blobs = blobs_}).status().code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OpenPostgresStore({.conninfo = conninfo_, .blobs = nullptr})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Open(/*pool_size=*/0).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// This build's migrations plus the next version, as the next release will
// add one: a column and a table (an index for blob garbage collection, say).
std::vector<PostgresMigration> WithVersion2(const char* sql) {
  std::vector<PostgresMigration> migrations(PostgresMigrations().begin(),
                                            PostgresMigrations().end());
  migrations.push_back({kPostgresSchemaVersion + 1, sql});
  return migrations;
}

constexpr const char* kVersion2 =
    "ALTER TABLE frames ADD COLUMN note TEXT; "
    "CREATE INDEX frames_by_digest ON frames (sha256);";

// A database of this build's version, in use, is upgraded to the next by a
// newer binary: its rows stay, and this build's store keeps working against
// it (migrations only add), as replicas of the older release do during a
// rolling upgrade.
TEST_F(PostgresStoreTest, UpgradesAnOlderSchemaKeepingItsRows) {
  absl::StatusOr<std::unique_ptr<Store>> store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->PutFrame(Frame("old", 0, MakePng(0))).ok());
  ASSERT_TRUE(
      (*store)->PutMask(Mask("old", 0, testing::GreyPng(32, 24, 1))).ok());
  std::unique_ptr<PgConnection> conn = Connect();
  ASSERT_NE(conn, nullptr);
  EXPECT_EQ(*PostgresSchemaVersion(*conn), kPostgresSchemaVersion);

  const std::vector<PostgresMigration> next = WithVersion2(kVersion2);
  ASSERT_TRUE(MigratePostgresSchema(*conn, next).ok());
  EXPECT_EQ(*PostgresSchemaVersion(*conn), kPostgresSchemaVersion + 1);
  // Applied once: a second run finds the new version and changes nothing.
  ASSERT_TRUE(MigratePostgresSchema(*conn, next).ok());

  EXPECT_EQ(*(*store)->ReadFrame("old", 0), MakePng(0));
  EXPECT_EQ(*(*store)->ReadMask("old", 0, MaskKind::kAnnotation),
            testing::GreyPng(32, 24, 1));
  EXPECT_EQ(*(*store)->PutFrame(Frame("old", 1, MakePng(1))),
            PutOutcome::kStored);
  absl::StatusOr<PgResult> note = conn->Exec(
      "SELECT count(*) FROM frames WHERE note IS NULL AND sequence_id = $1",
      {"old"});
  ASSERT_TRUE(note.ok()) << note.status();
  EXPECT_EQ(note->Int(0, 0), 2);
}

// A migration that fails half-way leaves the database as it was: the
// version, and what its first statements had made.
TEST_F(PostgresStoreTest, FailedMigrationChangesNothing) {
  ASSERT_TRUE(Open().ok());
  std::unique_ptr<PgConnection> conn = Connect();
  ASSERT_NE(conn, nullptr);
  const absl::Status failed = MigratePostgresSchema(
      *conn, WithVersion2("CREATE TABLE extra (x INT); "
                          "ALTER TABLE no_such_table ADD COLUMN y INT;"));
  EXPECT_EQ(failed.code(), absl::StatusCode::kInternal) << failed;
  EXPECT_TRUE(Contains(failed.message(), "SQLSTATE 42P01")) << failed;
  ExpectSafeMessage(failed);
  EXPECT_EQ(*PostgresSchemaVersion(*conn), kPostgresSchemaVersion);
  absl::StatusOr<PgResult> extra =
      conn->Exec("SELECT to_regclass('extra') IS NULL");
  ASSERT_TRUE(extra.ok()) << extra.status();
  EXPECT_EQ(extra->Text(0, 0), "t");
  ASSERT_TRUE(Open().ok());
}

TEST_F(PostgresStoreTest, NewerSchemaIsFailedPrecondition) {
  ASSERT_TRUE(Open().ok());
  std::unique_ptr<PgConnection> conn = Connect();
  ASSERT_NE(conn, nullptr);
  ASSERT_TRUE(MigratePostgresSchema(*conn, WithVersion2(kVersion2)).ok());
  absl::StatusOr<std::unique_ptr<Store>> store = Open();
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(Contains(
      store.status().message(),
      absl::StrCat("has schema version ", kPostgresSchemaVersion + 1,
                   "; this build understands up to ", kPostgresSchemaVersion)))
      << store.status();
  ExpectSafeMessage(store.status());
}

// Replicas starting at once on a fresh database: every open succeeds and
// each migration runs exactly once (its side effect counts the runs; the
// tables of version 1 have no IF NOT EXISTS, so a second run would fail).
TEST_F(PostgresStoreTest, ConcurrentOpensApplyEachMigrationOnce) {
  const std::vector<PostgresMigration> migrations = WithVersion2(
      "CREATE TABLE IF NOT EXISTS runs (n INT); INSERT INTO runs VALUES (1);");
  constexpr int kReplicas = 6;
  std::vector<std::unique_ptr<PgConnection>> conns;
  for (int i = 0; i < kReplicas; ++i) {
    conns.push_back(Connect());
    ASSERT_NE(conns.back(), nullptr);
  }
  std::vector<absl::Status> results(kReplicas);
  std::latch start(kReplicas);
  std::vector<std::thread> threads;
  for (int i = 0; i < kReplicas; ++i) {
    threads.emplace_back([&, i] {
      start.arrive_and_wait();
      results[i] = MigratePostgresSchema(*conns[i], migrations);
    });
  }
  for (std::thread& t : threads) t.join();
  for (const absl::Status& s : results) EXPECT_TRUE(s.ok()) << s;
  absl::StatusOr<PgResult> runs = conns[0]->Exec("SELECT count(*) FROM runs");
  ASSERT_TRUE(runs.ok()) << runs.status();
  EXPECT_EQ(runs->Int(0, 0), 1);
  absl::StatusOr<PgResult> versions =
      conns[0]->Exec("SELECT count(*), max(version) FROM schema_version");
  ASSERT_TRUE(versions.ok()) << versions.status();
  EXPECT_EQ(versions->Int(0, 0), 1);
  EXPECT_EQ(versions->Int(0, 1), kPostgresSchemaVersion + 1);
}

// The blob is durable before the row: when BlobStore::Put fails, nothing
// is recorded and the error is the blob store's.
TEST_F(PostgresStoreTest, FailedBlobPutRecordsNothing) {
  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenPostgresStore({.conninfo = conninfo_,
                         .blobs = std::make_shared<UnreachableBlobStore>()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<PutOutcome> put =
      (*store)->PutFrame(Frame("seq", 0, MakePng(0)));
  EXPECT_EQ(put.status().code(), absl::StatusCode::kUnavailable)
      << put.status();
  EXPECT_EQ((*store)->GetSequence("seq").status().code(),
            absl::StatusCode::kNotFound);
}

// Calls never hold two connections at once: a pool of one serves many
// threads without deadlock.
TEST_F(PostgresStoreTest, PoolOfOneServesManyThreads) {
  absl::StatusOr<std::unique_ptr<Store>> store = Open(/*pool_size=*/1);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 1; i <= 3; ++i) {
        const int index = 10 * t + i;
        if (!(*store)->PutFrame(Frame("seq", index, MakePng(index))).ok() ||
            !(*store)
                 ->PutMask(Mask("seq", index, testing::GreyPng(32, 24, t)))
                 .ok() ||
            !(*store)->PutPicks(t, {"seq"}, {Pick("seq", index, t, 0)}).ok()) {
          ++failures;
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ((*store)->GetSequence("seq")->frame_count, 13);
}

// PostgreSQL stopped under an open store: calls fail UNAVAILABLE naming the
// database (not the password); once it is back the same store serves
// again, without being reopened.
TEST_F(PostgresStoreTest, StoppedServerIsUnavailableThenServesWithoutReopen) {
  absl::StatusOr<std::unique_ptr<Store>> store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  ASSERT_TRUE(server_->Stop().ok());
  const absl::Status put =
      (*store)->PutFrame(Frame("seq", 1, MakePng(1))).status();
  const absl::Status get = (*store)->GetSequence("seq").status();
  const absl::Status list = (*store)->ListSequences().status();
  const absl::Status read = (*store)->ReadFrame("seq", 0).status();
  const absl::Status picks = (*store)->PutPicks(0, {"seq"}, {});
  ASSERT_TRUE(server_->Restart().ok());
  for (const absl::Status& s : {put, get, list, read, picks}) {
    EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable) << s;
    ExpectSafeMessage(s);
  }
  EXPECT_EQ(*(*store)->PutFrame(Frame("seq", 1, MakePng(1))),
            PutOutcome::kStored);
  absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("seq");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, 2);
}

// PostgreSQL SIGKILLed while a store writes, then restarted (WAL
// recovery): every acknowledged frame is there byte for byte, every
// listed frame is whole, and the same store goes on writing.
TEST_F(PostgresStoreTest, KilledServerKeepsEveryAcknowledgedFrame) {
  absl::StatusOr<std::unique_ptr<Store>> store = Open();
  ASSERT_TRUE(store.ok()) << store.status();
  std::mt19937 rng(2024);
  std::vector<int64_t> acknowledged;
  int64_t next = 0;
  for (int round = 0; round < 3; ++round) {
    std::mutex mu;
    std::vector<int64_t> acked_now;
    absl::Status first_error;
    std::atomic<bool> wrote{false};
    std::thread writer([&] {
      for (int64_t index = next;; ++index) {
        absl::StatusOr<PutOutcome> put =
            (*store)->PutFrame(Frame("kill", index, MakePng(index)));
        std::lock_guard<std::mutex> lock(mu);
        if (!put.ok()) {
          first_error = put.status();
          return;
        }
        acked_now.push_back(index);
        wrote = true;
      }
    });
    while (!wrote) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    std::this_thread::sleep_for(std::chrono::milliseconds(
        std::uniform_int_distribution<int>(10, 150)(rng)));
    ASSERT_TRUE(server_->Kill().ok());
    writer.join();
    EXPECT_EQ(first_error.code(), absl::StatusCode::kUnavailable)
        << first_error;
    ExpectSafeMessage(first_error);
    ASSERT_TRUE(server_->Restart().ok());
    acknowledged.insert(acknowledged.end(), acked_now.begin(), acked_now.end());
    ASSERT_FALSE(acknowledged.empty());
    // The frame in flight may or may not have been stored; go on after it.
    next = acknowledged.back() + 2;

    for (int64_t index : acknowledged) {
      absl::StatusOr<std::string> bytes = (*store)->ReadFrame("kill", index);
      ASSERT_TRUE(bytes.ok())
          << "acknowledged frame " << index << " lost: " << bytes.status();
      EXPECT_EQ(*bytes, MakePng(index));
    }
    absl::StatusOr<std::vector<FrameRecord>> visible =
        (*store)->ListFrames("kill", 0, next);
    ASSERT_TRUE(visible.ok()) << visible.status();
    for (const FrameRecord& record : *visible) {
      absl::StatusOr<std::string> bytes =
          (*store)->ReadFrame("kill", record.index);
      ASSERT_TRUE(bytes.ok()) << record.index << ": " << bytes.status();
    }
    EXPECT_LE(visible->size(), acknowledged.size() + round + 1);
  }
  EXPECT_GT(acknowledged.size(), 3u);
}

// Every way of failing to open names the database but never its password,
// whichever form the connection string has.
TEST_F(PostgresStoreTest, NoErrorMessageHoldsThePassword) {
  const std::string password = server_->password();
  const std::string elsewhere =
      absl::StrCat("postgresql://transeg:", password, "@127.0.0.1:1/db");
  const std::string wrong_password =
      absl::StrCat("postgresql://transeg:x", password,
                   "@127.0.0.1:", server_->port(), "/postgres");
  const std::string key_value = absl::StrCat(
      "host=127.0.0.1 port=1 dbname=db user=transeg password=", password);
  const std::string unparsable =
      absl::StrCat("postgresql://transeg:", password, "@[::1/db");
  for (const std::string& conninfo :
       {elsewhere, wrong_password, key_value, unparsable}) {
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenPostgresStore({.conninfo = conninfo, .blobs = blobs_});
    ASSERT_FALSE(store.ok());
    EXPECT_FALSE(Contains(store.status().message(), password))
        << store.status();
    if (conninfo != unparsable) {
      EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable)
          << store.status();
      EXPECT_TRUE(Contains(store.status().message(), "127.0.0.1:"))
          << store.status();
    }
  }
}

// A real full disk: the frames table on a 64 KiB tmpfs tablespace fills
// up. PutFrame is then RESOURCE_EXHAUSTED naming the database, every frame
// acknowledged before is intact, and what lives elsewhere still works.
TEST(PostgresStoreFullDiskTest, FullTablespaceIsResourceExhausted) {
  absl::StatusOr<std::unique_ptr<PostgresServer>> server =
      PostgresServer::Start();
  if (absl::IsNotFound(server.status())) {
    GTEST_SKIP() << server.status().message();
  }
  ASSERT_TRUE(server.ok()) << server.status();
  const std::filesystem::path disk = (*server)->dir() / "small";
  std::filesystem::create_directory(disk);
  struct stat owner;
  ASSERT_EQ(::stat((*server)->dir().c_str(), &owner), 0);
  const std::string options = absl::StrFormat(
      "size=64k,mode=0700,uid=%d,gid=%d", owner.st_uid, owner.st_gid);
  if (::mount("tmpfs", disk.c_str(), "tmpfs", 0, options.c_str()) != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs at " << disk
                 << ": this test needs CAP_SYS_ADMIN";
  }
  absl::StatusOr<std::string> db = (*server)->CreateDatabase();
  ASSERT_TRUE(db.ok()) << db.status();
  testing::ScopedTempDir blob_dir;
  std::shared_ptr<BlobStore> blobs =
      *FileBlobStore::Open(blob_dir.path() / "blobs");
  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenPostgresStore({.conninfo = *db, .blobs = blobs});
  ASSERT_TRUE(store.ok()) << store.status();
  {
    absl::StatusOr<PgConninfo> info = PgConninfo::Parse(*db);
    ASSERT_TRUE(info.ok());
    absl::StatusOr<std::unique_ptr<PgConnection>> admin =
        PgConnection::Open(*info, 5);
    ASSERT_TRUE(admin.ok()) << admin.status();
    // The path is the test's own, so it may be spliced into the DDL.
    ASSERT_TRUE((*admin)
                    ->ExecScript(absl::StrCat("CREATE TABLESPACE small "
                                              "LOCATION '",
                                              disk.string(), "'")
                                     .c_str())
                    .ok());
    const absl::Status moved = (*admin)->ExecScript(
        "ALTER TABLE frames SET TABLESPACE small; "
        "ALTER INDEX frames_pkey SET TABLESPACE small;");
    ASSERT_TRUE(moved.ok()) << moved;
  }
  ASSERT_TRUE((*store)->PutFrame(Frame("full", 0, MakePng(0))).ok());
  int64_t stored = 1;
  absl::Status full;
  for (; stored < 5000; ++stored) {
    absl::StatusOr<PutOutcome> put =
        (*store)->PutFrame(Frame("full", stored, MakePng(stored)));
    if (!put.ok()) {
      full = put.status();
      break;
    }
  }
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted) << full;
  EXPECT_TRUE(Contains(full.message(), "no space left for the store")) << full;
  EXPECT_TRUE(Contains(full.message(), "SQLSTATE 53100")) << full;
  EXPECT_FALSE(Contains(full.message(), (*server)->password())) << full;
  absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("full");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, stored);
  for (int64_t index = 0; index < stored; ++index) {
    ASSERT_EQ(*(*store)->ReadFrame("full", index), MakePng(index)) << index;
  }
  // label_maps live on the main disk.
  EXPECT_EQ(*(*store)->PutMask(Mask("full", 0, testing::GreyPng(32, 24, 2))),
            MaskOutcome::kStored);
  store->reset();
  ASSERT_TRUE((*server)->Kill().ok());
  ::umount2(disk.c_str(), MNT_DETACH);
}

}  // namespace
}  // namespace transeg::store
