#include "core/store/sqlite_schema.h"

#include <sqlite3.h>

#include <filesystem>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/store/sqlite_statement.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::store {
namespace {

class SqliteSchemaTest : public ::testing::Test {
 protected:
  void SetUp() override { Open(); }
  void TearDown() override { sqlite3_close(db_); }

  // (Re)opens the connection; closing rolls back what it left open.
  void Open() {
    sqlite3_close(db_);
    ASSERT_EQ(sqlite3_open(path_.c_str(), &db_), SQLITE_OK);
  }
  // The single value `sql` selects, as text.
  std::string Select(const char* sql) {
    absl::StatusOr<SqliteStatement> q = SqliteStatement::Prepare(db_, sql);
    EXPECT_TRUE(q.ok()) << q.status();
    EXPECT_TRUE(*q->Step()) << sql;
    return q->Text(0);
  }

  testing::ScopedTempDir dir_;
  const std::filesystem::path path_ = dir_.path() / "transeg.db";
  sqlite3* db_ = nullptr;
};

TEST_F(SqliteSchemaTest, NewDatabaseGetsTheCurrentVersionInWalMode) {
  ASSERT_TRUE(InitSqliteSchema(db_, path_).ok());
  EXPECT_EQ(Select("PRAGMA user_version"), absl::StrCat(kSqliteSchemaVersion));
  EXPECT_EQ(Select("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(Select("SELECT group_concat(name, ' ') FROM (SELECT name FROM "
                   "sqlite_schema WHERE type = 'table' ORDER BY name)"),
            "frames label_maps picks sequences");
  // Opening it again is a no-op.
  Open();
  ASSERT_TRUE(InitSqliteSchema(db_, path_).ok());
  EXPECT_EQ(Select("PRAGMA user_version"), absl::StrCat(kSqliteSchemaVersion));
}

TEST_F(SqliteSchemaTest, NewerVersionIsFailedPreconditionNamingBoth) {
  const int newer = kSqliteSchemaVersion + 1;
  ASSERT_TRUE(
      SqliteExec(db_, absl::StrCat("PRAGMA user_version = ", newer).c_str())
          .ok());
  EXPECT_EQ(InitSqliteSchema(db_, path_),
            absl::FailedPreconditionError(absl::StrCat(
                path_.string(), " has schema version ", newer,
                "; this build understands up to ", kSqliteSchemaVersion)));
  EXPECT_EQ(Select("PRAGMA user_version"), absl::StrCat(newer));
}

TEST_F(SqliteSchemaTest, FailedUpgradeLeavesTheOldVersion) {
  // A version-2 database whose sequences already have an fx column, so that
  // the intrinsics migration fails after the masks one has run.
  ASSERT_TRUE(SqliteExec(db_, R"sql(
    CREATE TABLE sequences (id TEXT PRIMARY KEY, width INTEGER NOT NULL,
      height INTEGER NOT NULL, created_ns INTEGER NOT NULL,
      updated_ns INTEGER NOT NULL, fx REAL) WITHOUT ROWID;
    CREATE TABLE frames (sequence_id TEXT NOT NULL REFERENCES sequences(id),
      idx INTEGER NOT NULL, sha256 TEXT NOT NULL, format TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, capture_time_ns INTEGER NOT NULL,
      camera_id TEXT NOT NULL, robot_id TEXT NOT NULL,
      stored_ns INTEGER NOT NULL, PRIMARY KEY (sequence_id, idx))
      WITHOUT ROWID;
    CREATE TABLE masks (sequence_id TEXT NOT NULL, idx INTEGER NOT NULL,
      sha256 TEXT NOT NULL, ontology TEXT NOT NULL, annotator TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, idx)) WITHOUT ROWID;
    INSERT INTO sequences VALUES ('seq', 32, 24, 1, 1, NULL);
    INSERT INTO frames VALUES ('seq', 0, 'f', 'png', 10, 0, '', '', 1);
    INSERT INTO masks VALUES ('seq', 0, 'm', 'o', 'a', 10, 1);
    PRAGMA user_version = 2;
  )sql")
                  .ok());
  EXPECT_EQ(
      InitSqliteSchema(db_, path_),
      absl::InternalError(absl::StrCat("cannot initialise ", path_.string(),
                                       ": duplicate column name: fx")));
  Open();
  EXPECT_EQ(Select("PRAGMA user_version"), "2");
  EXPECT_EQ(Select("SELECT count(*) FROM masks"), "1");
  EXPECT_EQ(Select("SELECT count(*) FROM label_maps"), "0");
}

}  // namespace
}  // namespace transeg::store
