#include "core/store/postgres_schema.h"

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// Version 1. Ids collate as "C" (byte order), whatever the database's
// locale: ListSequences orders by id as the SQLite store does, and an
// index never changes order with the server's libc or ICU version.
constexpr const char* kVersion1 = R"sql(
CREATE TABLE sequences (
  id          TEXT COLLATE "C" PRIMARY KEY,
  width       INTEGER NOT NULL,
  height      INTEGER NOT NULL,
  created_ns  BIGINT NOT NULL,
  updated_ns  BIGINT NOT NULL,
  fx          DOUBLE PRECISION,
  fy          DOUBLE PRECISION,
  cx          DOUBLE PRECISION,
  cy          DOUBLE PRECISION
);
CREATE TABLE frames (
  sequence_id      TEXT COLLATE "C" NOT NULL REFERENCES sequences (id),
  idx              BIGINT NOT NULL,
  sha256           TEXT NOT NULL,
  format           TEXT NOT NULL,
  size_bytes       BIGINT NOT NULL,
  capture_time_ns  BIGINT NOT NULL,
  camera_id        TEXT NOT NULL,
  robot_id         TEXT NOT NULL,
  stored_ns        BIGINT NOT NULL,
  PRIMARY KEY (sequence_id, idx)
);
CREATE TABLE label_maps (
  sequence_id  TEXT COLLATE "C" NOT NULL,
  idx          BIGINT NOT NULL,
  kind         TEXT NOT NULL,
  sha256       TEXT NOT NULL,
  ontology     TEXT NOT NULL,
  author       TEXT NOT NULL,
  confidence   DOUBLE PRECISION NOT NULL,
  size_bytes   BIGINT NOT NULL,
  stored_ns    BIGINT NOT NULL,
  PRIMARY KEY (sequence_id, kind, idx),
  FOREIGN KEY (sequence_id, idx) REFERENCES frames (sequence_id, idx)
);
CREATE TABLE picks (
  sequence_id  TEXT COLLATE "C" NOT NULL,
  round        INTEGER NOT NULL,
  rank         INTEGER NOT NULL,
  idx          BIGINT NOT NULL,
  diversity    DOUBLE PRECISION NOT NULL,
  uncertainty  DOUBLE PRECISION NOT NULL,
  score        DOUBLE PRECISION NOT NULL,
  strategy     TEXT NOT NULL,
  batch_begin  BIGINT NOT NULL,
  batch_end    BIGINT NOT NULL,
  stored_ns    BIGINT NOT NULL,
  PRIMARY KEY (sequence_id, round, rank),
  FOREIGN KEY (sequence_id, idx) REFERENCES frames (sequence_id, idx)
);
)sql";

// Version 2: the job board (core/store/postgres_job_board.h). A job's
// request and events are opaque bytes; submit_order is the claim order.
constexpr const char* kVersion2 = R"sql(
CREATE TABLE jobs (
  id               TEXT COLLATE "C" PRIMARY KEY,
  kind             TEXT NOT NULL,
  request          BYTEA NOT NULL,
  state            TEXT NOT NULL,
  owner            TEXT NOT NULL DEFAULT '',
  attempts         INTEGER NOT NULL DEFAULT 0,
  lease_expiry_ns  BIGINT NOT NULL DEFAULT 0,
  event_count      BIGINT NOT NULL DEFAULT 0,
  status_code      INTEGER NOT NULL DEFAULT 0,
  status_message   TEXT NOT NULL DEFAULT '',
  cancel_requested BOOLEAN NOT NULL DEFAULT FALSE,
  submit_order     BIGSERIAL NOT NULL,
  created_ns       BIGINT NOT NULL,
  updated_ns       BIGINT NOT NULL
);
CREATE INDEX jobs_by_state ON jobs (state, submit_order);
CREATE TABLE job_events (
  job_id  TEXT COLLATE "C" NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
  seq     BIGINT NOT NULL,
  payload BYTEA NOT NULL,
  PRIMARY KEY (job_id, seq)
);
)sql";

constexpr PostgresMigration kMigrations[] = {
    {1, kVersion1},
    {2, kVersion2},
};
static_assert(std::size(kMigrations) == kPostgresSchemaVersion);

// The version of a database whose schema_version table exists.
absl::StatusOr<int> StoredVersion(PgConnection& conn) {
  TRANSEG_ASSIGN_OR_RETURN(PgResult r,
                           conn.Exec("SELECT version FROM schema_version"));
  return r.rows() == 0 ? 0 : static_cast<int>(r.Int(0, 0));
}

absl::StatusOr<bool> HasVersionTable(PgConnection& conn) {
  TRANSEG_ASSIGN_OR_RETURN(
      PgResult r,
      conn.Exec("SELECT to_regclass('schema_version') IS NOT NULL"));
  return r.Text(0, 0) == "t";
}

// The body of MigratePostgresSchema's transaction.
absl::Status Migrate(PgConnection& conn,
                     absl::Span<const PostgresMigration> migrations) {
  TRANSEG_RETURN_IF_ERROR(
      conn.Exec("SELECT pg_advisory_xact_lock($1)", {kPostgresSchemaLockKey})
          .status());
  // Checked first rather than CREATE TABLE IF NOT EXISTS, which needs the
  // CREATE privilege even when the table is there.
  TRANSEG_ASSIGN_OR_RETURN(const bool has_table, HasVersionTable(conn));
  if (!has_table) {
    // One row at most: the key can only be TRUE.
    TRANSEG_RETURN_IF_ERROR(conn.ExecScript(
        "CREATE TABLE schema_version ("
        "  singleton BOOLEAN PRIMARY KEY DEFAULT TRUE CHECK (singleton),"
        "  version INTEGER NOT NULL)"));
  }
  TRANSEG_ASSIGN_OR_RETURN(const int version,
                           has_table ? StoredVersion(conn) : 0);
  const int target = migrations.empty() ? 0 : migrations.back().version;
  // The version guards against an older binary misreading newer data.
  if (version > target) {
    return absl::FailedPreconditionError(absl::StrCat(
        "PostgreSQL database ", conn.info().where(), " has schema version ",
        version, "; this build understands up to ", target));
  }
  if (version == target) return absl::OkStatus();
  for (const PostgresMigration& m : migrations) {
    if (m.version <= version) continue;
    TRANSEG_RETURN_IF_ERROR(conn.ExecScript(m.sql));
  }
  return conn
      .Exec(
          "INSERT INTO schema_version (version) VALUES ($1) "
          "ON CONFLICT (singleton) DO UPDATE SET version = excluded.version",
          {target})
      .status();
}

}  // namespace

absl::Span<const PostgresMigration> PostgresMigrations() { return kMigrations; }

absl::StatusOr<int> PostgresSchemaVersion(PgConnection& conn) {
  TRANSEG_ASSIGN_OR_RETURN(const bool has_table, HasVersionTable(conn));
  if (!has_table) return 0;
  return StoredVersion(conn);
}

absl::Status MigratePostgresSchema(
    PgConnection& conn, absl::Span<const PostgresMigration> migrations) {
  TRANSEG_RETURN_IF_ERROR(conn.Exec("BEGIN").status());
  absl::Status status = Migrate(conn, migrations);
  if (status.ok()) status = conn.Exec("COMMIT").status();
  if (!status.ok() && conn.InTransaction()) {
    conn.Exec("ROLLBACK").IgnoreError();
  }
  return status;
}

}  // namespace transeg::store
