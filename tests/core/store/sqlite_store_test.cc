// The SQLite store's own tests: its database file's schema versions and
// their upgrades. What every Store does is checked against every back end,
// SQLite included, by store_conformance_test.cc.
#include "core/store/sqlite_store.h"

#include <sqlite3.h>

#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/store/file_blob_store.h"
#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "tests/core/store/store_test_data.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::store {
namespace {

// A schema-2 database (one annotation per frame in `masks`) opens as
// schema 3 with its masks kept as annotations.
TEST(SqliteStoreMigrationTest, UpgradesSchema2Masks) {
  testing::ScopedTempDir dir;
  const std::string png = testing::GreyPng(32, 24, 3);
  {
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenSqliteStore({.data_dir = dir.path()});
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->PutFrame(Frame("seq", 1, MakePng(1))).ok());
    ASSERT_TRUE((*store)->PutMask(Mask("seq", 1, png, "old")).ok());
  }
  // Turn the database back into what schema 2 wrote.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  const char* downgrade = R"sql(
    CREATE TABLE masks (sequence_id TEXT NOT NULL, idx INTEGER NOT NULL,
      sha256 TEXT NOT NULL, ontology TEXT NOT NULL, annotator TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, idx)) WITHOUT ROWID;
    INSERT INTO masks SELECT sequence_id, idx, sha256, ontology, author,
      size_bytes, stored_ns FROM label_maps;
    DROP TABLE label_maps;
    DROP TABLE picks;
    ALTER TABLE sequences DROP COLUMN fx;
    ALTER TABLE sequences DROP COLUMN fy;
    ALTER TABLE sequences DROP COLUMN cx;
    ALTER TABLE sequences DROP COLUMN cy;
    PRAGMA user_version = 2;
  )sql";
  ASSERT_EQ(sqlite3_exec(db, downgrade, nullptr, nullptr, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);

  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenSqliteStore({.data_dir = dir.path()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<std::vector<MaskRecord>> masks =
      (*store)->ListMasks("seq", MaskKind::kAnnotation);
  ASSERT_TRUE(masks.ok()) << masks.status();
  ASSERT_EQ(masks->size(), 1u);
  EXPECT_EQ((*masks)[0].author, "old");
  EXPECT_EQ(*(*store)->ReadMask("seq", 1, MaskKind::kAnnotation), png);
  EXPECT_TRUE((*store)->ListPicks("seq")->empty());
}

// A database as schema 3 wrote it (its CREATE statements verbatim) opens as
// schema 4: its sequences have no intrinsics, its frames are intact, and a
// later upload sets the intrinsics.
TEST(SqliteStoreMigrationTest, UpgradesSchema3WithoutIntrinsics) {
  testing::ScopedTempDir dir;
  const std::string png = MakePng(7);
  {
    absl::StatusOr<std::unique_ptr<FileBlobStore>> blobs =
        FileBlobStore::Open(dir.path() / "blobs");
    ASSERT_TRUE(blobs.ok()) << blobs.status();
    ASSERT_TRUE((*blobs)->Put(png).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  const std::string schema3 = absl::StrFormat(R"sql(
    CREATE TABLE sequences (
      id TEXT PRIMARY KEY, width INTEGER NOT NULL, height INTEGER NOT NULL,
      created_ns INTEGER NOT NULL, updated_ns INTEGER NOT NULL) WITHOUT ROWID;
    CREATE TABLE frames (
      sequence_id TEXT NOT NULL REFERENCES sequences(id),
      idx INTEGER NOT NULL, sha256 TEXT NOT NULL, format TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, capture_time_ns INTEGER NOT NULL,
      camera_id TEXT NOT NULL, robot_id TEXT NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, idx)) WITHOUT ROWID;
    CREATE TABLE label_maps (
      sequence_id TEXT NOT NULL, idx INTEGER NOT NULL, kind TEXT NOT NULL,
      sha256 TEXT NOT NULL, ontology TEXT NOT NULL, author TEXT NOT NULL,
      confidence REAL NOT NULL, size_bytes INTEGER NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, kind, idx),
      FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx))
      WITHOUT ROWID;
    CREATE TABLE picks (
      sequence_id TEXT NOT NULL, round INTEGER NOT NULL,
      rank INTEGER NOT NULL, idx INTEGER NOT NULL, diversity REAL NOT NULL,
      uncertainty REAL NOT NULL, score REAL NOT NULL, strategy TEXT NOT NULL,
      batch_begin INTEGER NOT NULL, batch_end INTEGER NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, round, rank),
      FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx))
      WITHOUT ROWID;
    INSERT INTO sequences VALUES ('old', 32, 24, 100, 200);
    INSERT INTO frames VALUES ('old', 7, '%s', 'png', %d, 1007, 'front', '',
                               200);
    PRAGMA user_version = 3;
  )sql",
                                              Sha256Hex(png), png.size());
  ASSERT_EQ(sqlite3_exec(db, schema3.c_str(), nullptr, nullptr, nullptr),
            SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);

  {
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenSqliteStore({.data_dir = dir.path()});
    ASSERT_TRUE(store.ok()) << store.status();
    absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("old");
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_FALSE(info->intrinsics.has_value());
    EXPECT_EQ(info->frame_count, 1);
    EXPECT_EQ(info->stored_ranges, (std::vector<IndexRange>{{7, 8}}));
    EXPECT_EQ(info->created_time_ns, 100);
    EXPECT_EQ(*(*store)->ReadFrame("old", 7), png);
    absl::StatusOr<std::vector<FrameRecord>> records =
        (*store)->ListFrames("old", 0, 100);
    ASSERT_TRUE(records.ok()) << records.status();
    ASSERT_EQ(records->size(), 1u);
    EXPECT_EQ((*records)[0].camera_id, "front");
    EXPECT_EQ((*records)[0].capture_time_ns, 1007);
    EXPECT_EQ(*(*store)->PutFrame(
                  WithIntrinsics(Frame("old", 8, MakePng(8)), kKitti)),
              PutOutcome::kStored);
  }
  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenSqliteStore({.data_dir = dir.path()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("old");
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_TRUE(info->intrinsics.has_value());
  EXPECT_EQ(*info->intrinsics, kKitti);
  EXPECT_EQ(info->frame_count, 2);

  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* version = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &version, nullptr),
      SQLITE_OK);
  ASSERT_EQ(sqlite3_step(version), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(version, 0), 4);
  sqlite3_finalize(version);
  sqlite3_close(db);
}

TEST(SequenceIdTest, Validates) {
  EXPECT_TRUE(ValidateSequenceId("rellis-00000_front.v2").ok());
  EXPECT_FALSE(ValidateSequenceId("a/b").ok());
  EXPECT_FALSE(ValidateSequenceId(std::string(129, 'a')).ok());
}

TEST(IndexRangesTest, MergesRuns) {
  EXPECT_EQ(IndicesToRanges({}), std::vector<IndexRange>{});
  EXPECT_EQ(IndicesToRanges({0, 1, 2, 4, 6, 7}),
            (std::vector<IndexRange>{{0, 3}, {4, 5}, {6, 8}}));
}

}  // namespace
}  // namespace transeg::store
