// File: core/store/blob_store.h
//
// Content-addressed, crash-safe blob files under a directory. A blob is named
// by the lowercase hex SHA-256 of its bytes and lives at
// <root>/<first two hex digits>/<remaining 62 hex digits>.
//
// Durability protocol of Put (why each step is needed):
//   1. write the bytes to <root>/tmp/<unique> and fsync it, so the data is on
//      disk before any name points at it;
//   2. rename it to its final name (atomic on POSIX: a reader sees either no
//      file or the whole file, never a prefix);
//   3. fsync the shard directory, so the rename itself survives a crash.
// Only after Put returns OK may a caller record the digest elsewhere (the
// SQLite row); a crash before that leaves at worst an unreferenced blob.
#ifndef TRANSEG_CORE_STORE_BLOB_STORE_H_
#define TRANSEG_CORE_STORE_BLOB_STORE_H_

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/util/sha256.h"

namespace transeg::store {

class BlobStore {
 public:
  // Opens (creating if needed) a blob directory at `root` and removes
  // leftovers of interrupted writes from <root>/tmp.
  // Errors: INTERNAL when the directory cannot be created or listed.
  static absl::StatusOr<std::unique_ptr<BlobStore>> Open(
      const std::filesystem::path& root);

  BlobStore(const BlobStore&) = delete;
  BlobStore& operator=(const BlobStore&) = delete;

  // Stores `bytes` durably (protocol above) and returns its digest. Storing
  // bytes that are already present is a no-op returning the same digest.
  // Errors (nothing is then referenced; the message names the file):
  // RESOURCE_EXHAUSTED when the file system is full (ENOSPC, EDQUOT);
  // INTERNAL on any other I/O failure.
  // Thread-safe.
  absl::StatusOr<std::string> Put(std::string_view bytes);

  // Returns the bytes of the blob named `digest`.
  // Errors: NOT_FOUND when absent; DATA_LOSS when the file's content no longer
  // hashes to `digest` (disk corruption); INTERNAL on read failure.
  // Thread-safe.
  absl::StatusOr<std::string> Get(const std::string& digest) const;

  // True when a blob named `digest` is present (content not verified).
  bool Contains(const std::string& digest) const;

  // Path of the blob file for `digest` (whether or not it exists).
  std::filesystem::path PathFor(const std::string& digest) const;

 private:
  explicit BlobStore(std::filesystem::path root) : root_(std::move(root)) {}

  const std::filesystem::path root_;
};

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_BLOB_STORE_H_
