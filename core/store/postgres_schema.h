// File: core/store/postgres_schema.h
//
// The PostgreSQL store's schema and its migrations, internal to core/store
// (docs/store.md, "PostgreSQL", describes the tables). The version is the one
// row of table schema_version:
//   1  sequences, frames, label_maps, picks: the tables of SQLite schema 4
//      in PostgreSQL types (BIGINT, DOUBLE PRECISION, TEXT COLLATE "C").
//   2  jobs, job_events: the job board (postgres_job_board.h).
#ifndef TRANSEG_CORE_STORE_POSTGRES_SCHEMA_H_
#define TRANSEG_CORE_STORE_POSTGRES_SCHEMA_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/store/postgres_connection.h"

namespace transeg::store {

// One step of the schema's history: `sql` (statements without values)
// brings a database at version `version` - 1 to `version`.
struct PostgresMigration {
  int version;
  const char* sql;
};

// This build's migrations, in order (element i has version i + 1). A new
// version appends one and never edits an earlier one: replicas of the
// previous release may be running it against the same database.
absl::Span<const PostgresMigration> PostgresMigrations();

// The version this build writes and the newest it understands.
inline constexpr int kPostgresSchemaVersion = 2;

// The key of the transaction-level advisory lock that migrations hold
// (pg_advisory_xact_lock): the bytes of "transeg1".
inline constexpr int64_t kPostgresSchemaLockKey = 0x7472616e73656731;

// Brings the database of `conn` to the last version of `migrations`, in one
// transaction that first takes the advisory lock kPostgresSchemaLockKey, so
// that replicas opening one database at once wait for each other: the first
// applies what is missing, the others find it done. The migrations and the
// new version commit together or not at all; a database already at that
// version is only read.
// REQUIRES: `conn` is outside any transaction; migrations[i].version == i + 1.
// Errors: FAILED_PRECONDITION when the database has a newer version (naming
// both); PgConnection::Exec's errors otherwise, with nothing changed.
absl::Status MigratePostgresSchema(
    PgConnection& conn,
    absl::Span<const PostgresMigration> migrations = PostgresMigrations());

// The database's schema version; 0 when it has none yet.
// Errors: PgConnection::Exec's.
absl::StatusOr<int> PostgresSchemaVersion(PgConnection& conn);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_POSTGRES_SCHEMA_H_
