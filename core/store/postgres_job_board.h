// File: core/store/postgres_job_board.h
//
// The JobBoard of replicas: jobs and their events as rows in PostgreSQL
// (tables `jobs` and `job_events`, created by the PostgreSQL store's schema,
// docs/store.md "PostgreSQL"), shared by every server over one database.
//
//   - Claims are `UPDATE ... WHERE id = (SELECT ... FOR UPDATE SKIP LOCKED
//     LIMIT 1)`: concurrent claimants on any number of replicas skip the
//     row another one is claiming, so each claim gets a different job and
//     none waits on another.
//   - Leases are measured on the database's clock (clock_timestamp()), so
//     replicas whose clocks disagree still agree on when a lease ran out.
//   - An event is inserted under the job's row lock, in the transaction
//     that checks the owner: a replica that lost the job cannot add to it.
//   - AwaitChange polls the job's row every 50 ms (a follower costs one
//     indexed read per poll; LISTEN/NOTIFY would need a connection per
//     follower).
#ifndef TRANSEG_CORE_STORE_POSTGRES_JOB_BOARD_H_
#define TRANSEG_CORE_STORE_POSTGRES_JOB_BOARD_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/store/job_board.h"

namespace transeg::store {

struct PostgresJobBoardOptions {
  // libpq connection string (URI or key=value) of the store's database.
  std::string conninfo;
  // Connections kept open at most.
  int pool_size = 4;
  // Limit on establishing one connection, seconds.
  int connect_timeout_s = 10;
};

// Connects to the database and checks that its schema has the job tables
// (OpenPostgresStore creates them; open the store first).
// Errors: INVALID_ARGUMENT for a connection string libpq cannot parse;
// UNAVAILABLE when the database cannot be reached (naming host:port/db,
// never the password); FAILED_PRECONDITION when the job tables are missing.
absl::StatusOr<std::unique_ptr<JobBoard>> OpenPostgresJobBoard(
    const PostgresJobBoardOptions& options);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_POSTGRES_JOB_BOARD_H_
