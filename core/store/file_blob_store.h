// File: core/store/file_blob_store.h
//
// The embedded BlobStore: crash-safe files under a directory. A blob lives at
// <root>/<first two hex digits>/<remaining 62 hex digits>.
//
// Durability protocol of Put (why each step is needed):
//   1. write the bytes to <root>/tmp/<unique> and fsync it, so the data is on
//      disk before any name points at it;
//   2. rename it to its final name (atomic on POSIX: a reader sees either no
//      file or the whole file, never a prefix);
//   3. fsync the shard directory, so the rename itself survives a crash.
#ifndef TRANSEG_CORE_STORE_FILE_BLOB_STORE_H_
#define TRANSEG_CORE_STORE_FILE_BLOB_STORE_H_

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/store/blob_store.h"

namespace transeg::store {

class FileBlobStore final : public BlobStore {
 public:
  // Opens (creating if needed) a blob directory at `root` and removes
  // leftovers of interrupted writes from <root>/tmp.
  // Errors: INTERNAL when the directory cannot be created or listed.
  static absl::StatusOr<std::unique_ptr<FileBlobStore>> Open(
      const std::filesystem::path& root);

  FileBlobStore(const FileBlobStore&) = delete;
  FileBlobStore& operator=(const FileBlobStore&) = delete;

  // BlobStore (blob_store.h). Put's RESOURCE_EXHAUSTED is ENOSPC or EDQUOT;
  // messages name the file.
  absl::StatusOr<std::string> Put(std::string_view bytes) override;
  absl::StatusOr<std::string> Get(const std::string& digest) const override;
  std::string Location() const override { return root_.string(); }

  // True when a blob named `digest` is present (content not verified).
  bool Contains(const std::string& digest) const;

  // Path of the blob file for `digest` (whether or not it exists).
  std::filesystem::path PathFor(const std::string& digest) const;

 private:
  explicit FileBlobStore(std::filesystem::path root) : root_(std::move(root)) {}

  const std::filesystem::path root_;
};

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_FILE_BLOB_STORE_H_
