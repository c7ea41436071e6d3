// File: core/store/postgres_store.h
//
// The Store for replicas: metadata rows in a PostgreSQL database, the
// encoded frames and masks in a BlobStore (a FileBlobStore on a shared
// volume, or an object store), so that several server processes can serve
// one set of sequences. docs/store.md ("PostgreSQL") describes the schema.
//
// It keeps the contract of store.h across processes: PutFrame makes the blob
// durable first (BlobStore::Put), then commits the row in one transaction
// that holds the sequence's row lock while it re-checks the index, the size
// and the intrinsics, so two replicas writing one sequence never both win an
// index nor store two sizes; OK is returned only after COMMIT (with
// synchronous_commit on: the WAL is flushed).
//
// Errors, besides those store.h lists for each method (messages name the
// database as "host:port/db" and never hold the password):
//   UNAVAILABLE: the database cannot be reached (refused, restarted,
//     network cut). The next call reconnects: a restarted PostgreSQL needs
//     no restart of the store, and a call that finds its idle connection
//     dead tries once more on a new one before failing;
//   RESOURCE_EXHAUSTED: also PostgreSQL's SQLSTATE class 53 (53100: the
//     database's disk is full; nothing is then acknowledged);
//   ABORTED: a write kept losing conflicts with other writers (serialization
//     failure, deadlock) after PgConnectionPool::kMaxAttempts tries;
//   INTERNAL: any other database error, with its SQLSTATE.
#ifndef TRANSEG_CORE_STORE_POSTGRES_STORE_H_
#define TRANSEG_CORE_STORE_POSTGRES_STORE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/io/image.h"
#include "core/store/blob_store.h"
#include "core/store/store.h"

namespace transeg::store {

struct PostgresStoreOptions {
  // libpq connection string: "postgresql://user:password@host:5432/db" or
  // "host=... port=... dbname=... user=... password=...". Messages name only
  // its host, port and database. The user must be allowed to create tables
  // in the database (owning it does) for the first open and each upgrade.
  std::string conninfo;
  // Where the frame and mask bytes live; required. Every replica must see
  // the same blobs (a shared directory or bucket).
  std::shared_ptr<BlobStore> blobs;
  // Largest encoded frame accepted, in bytes. Default: 64 MiB.
  int64_t max_frame_bytes = int64_t{64} << 20;
  // Most pixels a frame may declare, checked from its header before it is
  // decoded (io::DecodeImage). Default io::kDefaultMaxFramePixels.
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
  // Most connections the store holds; calls beyond wait for one. Each
  // connection is a server process on the PostgreSQL side. Default: 4.
  int pool_size = 4;
  // Seconds to wait for a new connection before UNAVAILABLE, unless the
  // connection string sets connect_timeout. Default: 10.
  int connect_timeout_s = 10;
};

// Connects, and creates or upgrades the schema (in one transaction under an
// advisory lock, so replicas may open one database at once).
// Errors: INVALID_ARGUMENT for an empty or unparsable conninfo, no blobs, or
// a pool_size < 1; UNAVAILABLE when the database cannot be reached;
// FAILED_PRECONDITION when the database was written by a newer schema
// version; INTERNAL (with the SQLSTATE) when the schema cannot be made, e.g.
// for want of the CREATE privilege.
absl::StatusOr<std::unique_ptr<Store>> OpenPostgresStore(
    const PostgresStoreOptions& options);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_POSTGRES_STORE_H_
