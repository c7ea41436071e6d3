// File: core/store/sqlite_store.h
//
// The embedded Store: SQLite (WAL, synchronous=FULL) for metadata and a
// content-addressed BlobStore for the encoded frames, both under one data
// directory:
//   <data_dir>/transeg.db      the database (plus -wal/-shm files)
//   <data_dir>/blobs/          frame bytes named by SHA-256
//
// PutFrame writes and fsyncs the blob first and commits the row second, so a
// row that is visible always names a complete blob; a crash in between
// leaves only an unreferenced blob. A full disk (ENOSPC from a blob write,
// SQLITE_FULL from the database) is RESOURCE_EXHAUSTED naming the data
// directory; the failed write is rolled back and the store stays usable.
#ifndef TRANSEG_CORE_STORE_SQLITE_STORE_H_
#define TRANSEG_CORE_STORE_SQLITE_STORE_H_

#include <cstdint>
#include <filesystem>
#include <memory>

#include "absl/status/statusor.h"
#include "core/io/image.h"
#include "core/store/store.h"

namespace transeg::store {

struct SqliteStoreOptions {
  // Directory holding the database and the blobs; created if missing.
  std::filesystem::path data_dir;
  // Largest encoded frame accepted, in bytes. Default: 64 MiB.
  int64_t max_frame_bytes = int64_t{64} << 20;
  // Most pixels a frame may declare, checked from its header before it is
  // decoded (io::DecodeImage). Default io::kDefaultMaxFramePixels.
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
};

// Opens (creating if needed) the store in options.data_dir.
// Errors: INVALID_ARGUMENT for an empty data_dir; FAILED_PRECONDITION when the
// database was written by a newer schema version; INTERNAL on I/O or SQLite
// failure.
absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(
    const SqliteStoreOptions& options);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_SQLITE_STORE_H_
