// File: core/store/sqlite_schema.h
//
// The SQLite store's schema and its migrations, internal to core/store. The
// schema version is the database's PRAGMA user_version (docs/store.md
// describes the tables):
//   1  sequences, frames;
//   2  masks (one annotation per frame);
//   3  label_maps (masks of every kind, with a confidence) replacing masks,
//      and picks;
//   4  nullable camera intrinsics fx, fy, cx, cy on sequences.
#ifndef TRANSEG_CORE_STORE_SQLITE_SCHEMA_H_
#define TRANSEG_CORE_STORE_SQLITE_SCHEMA_H_

#include <sqlite3.h>

#include <filesystem>

#include "absl/status/status.h"

namespace transeg::store {

// The version this build writes and the newest it understands.
inline constexpr int kSqliteSchemaVersion = 4;

// Sets the connection's durability (WAL, synchronous=FULL: every commit
// fsyncs the WAL, which PutFrame's acknowledgement relies on) and brings the
// database `db` at `db_path` to kSqliteSchemaVersion: a new one gets every
// table, an older one is upgraded in one BEGIN IMMEDIATE transaction together
// with its new user_version, so an interrupted upgrade leaves the old version
// intact.
// Errors: FAILED_PRECONDITION when the database has a newer version (naming
// both); SqliteError's Status ("cannot initialise <db_path>: ...") otherwise.
absl::Status InitSqliteSchema(sqlite3* db,
                              const std::filesystem::path& db_path);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_SQLITE_SCHEMA_H_
