#include "core/store/sqlite_schema.h"

#include <sqlite3.h>

#include <chrono>
#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/store/sqlite_statement.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// The current schema. Every table is created if missing, so that a new
// database gets them all and an older one the tables added since.
constexpr const char* kSchema = R"sql(
PRAGMA journal_mode = WAL;
PRAGMA synchronous = FULL;
PRAGMA foreign_keys = ON;
CREATE TABLE IF NOT EXISTS sequences (
  id          TEXT PRIMARY KEY,
  width       INTEGER NOT NULL,
  height      INTEGER NOT NULL,
  created_ns  INTEGER NOT NULL,
  updated_ns  INTEGER NOT NULL,
  fx          REAL,
  fy          REAL,
  cx          REAL,
  cy          REAL
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS frames (
  sequence_id      TEXT NOT NULL REFERENCES sequences(id),
  idx              INTEGER NOT NULL,
  sha256           TEXT NOT NULL,
  format           TEXT NOT NULL,
  size_bytes       INTEGER NOT NULL,
  capture_time_ns  INTEGER NOT NULL,
  camera_id        TEXT NOT NULL,
  robot_id         TEXT NOT NULL,
  stored_ns        INTEGER NOT NULL,
  PRIMARY KEY (sequence_id, idx)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS label_maps (
  sequence_id  TEXT NOT NULL,
  idx          INTEGER NOT NULL,
  kind         TEXT NOT NULL,
  sha256       TEXT NOT NULL,
  ontology     TEXT NOT NULL,
  author       TEXT NOT NULL,
  confidence   REAL NOT NULL,
  size_bytes   INTEGER NOT NULL,
  stored_ns    INTEGER NOT NULL,
  PRIMARY KEY (sequence_id, kind, idx),
  FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS picks (
  sequence_id  TEXT NOT NULL,
  round        INTEGER NOT NULL,
  rank         INTEGER NOT NULL,
  idx          INTEGER NOT NULL,
  diversity    REAL NOT NULL,
  uncertainty  REAL NOT NULL,
  score        REAL NOT NULL,
  strategy     TEXT NOT NULL,
  batch_begin  INTEGER NOT NULL,
  batch_end    INTEGER NOT NULL,
  stored_ns    INTEGER NOT NULL,
  PRIMARY KEY (sequence_id, round, rank),
  FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx)
) WITHOUT ROWID;
)sql";

// What an older database needs beyond kSchema's CREATE TABLE IF NOT EXISTS:
// `sql` runs, in the order listed, on a database whose version lies in
// [first, last], inside the upgrade transaction. Version 0 is a new
// database, which kSchema has just created in its current form.
struct Migration {
  int first;
  int last;
  const char* sql;
};
constexpr Migration kMigrations[] = {
    // 1 -> 2 only added `masks`, which kSchema no longer creates: a version-1
    // database has no masks to keep.
    // 2 -> 3: the one annotation per frame kept in `masks` moves to
    // label_maps as kind 'annotation' (kSchema created label_maps and picks).
    {2, 2, R"sql(
INSERT INTO label_maps (sequence_id, idx, kind, sha256, ontology, author,
                        confidence, size_bytes, stored_ns)
  SELECT sequence_id, idx, 'annotation', sha256, ontology, annotator, 0,
         size_bytes, stored_ns FROM masks;
DROP TABLE masks;
)sql"},
    // 3 -> 4: intrinsics on sequences; NULL (the default of an added column)
    // is "none", which is what the sequences of versions 1-3 have.
    {1, 3, R"sql(
ALTER TABLE sequences ADD COLUMN fx REAL;
ALTER TABLE sequences ADD COLUMN fy REAL;
ALTER TABLE sequences ADD COLUMN cx REAL;
ALTER TABLE sequences ADD COLUMN cy REAL;
)sql"},
};

// The database's PRAGMA user_version; 0 for a new one.
absl::StatusOr<int> UserVersion(sqlite3* db) {
  TRANSEG_ASSIGN_OR_RETURN(SqliteStatement q,
                           SqliteStatement::Prepare(db, "PRAGMA user_version"));
  TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
  return row ? static_cast<int>(q.Int(0)) : 0;
}

absl::Status InitSqliteSchemaOnce(sqlite3* db,
                                  const std::filesystem::path& db_path) {
  // The schema version guards against an older binary misreading newer data.
  TRANSEG_ASSIGN_OR_RETURN(const int version, UserVersion(db));
  if (version > kSqliteSchemaVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat(db_path.string(), " has schema version ", version,
                     "; this build understands up to ", kSqliteSchemaVersion));
  }
  // One script, so that every failure reads "cannot initialise"; the
  // migrations and the new version commit together or not at all.
  std::string script = absl::StrCat(kSchema, "BEGIN IMMEDIATE;");
  for (const Migration& m : kMigrations) {
    if (version >= m.first && version <= m.last)
      absl::StrAppend(&script, m.sql);
  }
  absl::StrAppend(&script, "PRAGMA user_version = ", kSqliteSchemaVersion,
                  "; COMMIT;");
  return SqliteExec(db, script.c_str(),
                    absl::StrCat("cannot initialise ", db_path.string()));
}

}  // namespace

absl::Status InitSqliteSchema(sqlite3* db,
                              const std::filesystem::path& db_path) {
  // Several processes opening one fresh directory at once (the CLI's
  // embedded server beside a server) can meet SQLITE_BUSY here without the
  // busy handler being called: SQLite's deadlock avoidance, when one
  // connection's read must become a write while another's is pending. The
  // other connection is initialising the same schema, so wait a little and
  // run it again (every statement is idempotent).
  constexpr int kAttempts = 20;
  for (int attempt = 1;; ++attempt) {
    absl::Status status = InitSqliteSchemaOnce(db, db_path);
    if (status.ok() || sqlite3_errcode(db) != SQLITE_BUSY ||
        attempt == kAttempts) {
      return status;
    }
    if (!sqlite3_get_autocommit(db)) {
      sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5 * attempt));
  }
}

}  // namespace transeg::store
