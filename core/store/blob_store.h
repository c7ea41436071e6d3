// File: core/store/blob_store.h
//
// Content-addressed storage of immutable byte strings (encoded frames, label
// PNGs). A blob is named by the lowercase hex SHA-256 of its bytes, so a
// name is never reused for other bytes and writing the same bytes twice is
// harmless. Implementations:
//   file_blob_store.h  files under a local directory (the embedded store);
//   s3_blob_store.h    objects in an S3-compatible bucket (replicas).
//
// Contract shared by every implementation (the stores rely on it):
//   - Put returns OK only once the bytes are durable under their name; only
//     then may a caller record the digest elsewhere (a database row). A
//     failure or crash before that leaves at worst an unreferenced blob.
//   - Get verifies the bytes against the digest (DATA_LOSS when they
//     differ): corruption is reported, never served.
//   - Every method is thread-safe.
#ifndef TRANSEG_CORE_STORE_BLOB_STORE_H_
#define TRANSEG_CORE_STORE_BLOB_STORE_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace transeg::store {

class BlobStore {
 public:
  virtual ~BlobStore() = default;

  // Stores `bytes` durably and returns its digest. Bytes already present:
  // no-op returning the same digest.
  // Errors (nothing is then referenced; the message names the location):
  //   RESOURCE_EXHAUSTED: no room (full file system, quota, bucket full);
  //   UNAVAILABLE: the storage service cannot be reached (retry later);
  //   INTERNAL: any other failure.
  virtual absl::StatusOr<std::string> Put(std::string_view bytes) = 0;

  // Returns the bytes of the blob named `digest`.
  // Errors: INVALID_ARGUMENT when `digest` is not 64 lowercase hex digits;
  // NOT_FOUND when absent; DATA_LOSS when the content no longer hashes to
  // `digest`; UNAVAILABLE when the storage service cannot be reached;
  // INTERNAL on other read failures.
  virtual absl::StatusOr<std::string> Get(const std::string& digest) const = 0;

  // Where the blobs live, for messages and logs ("/data/blobs",
  // "s3://frames at http://127.0.0.1:8080"). Never holds credentials.
  virtual std::string Location() const = 0;
};

// True when `digest` is 64 lowercase hex digits (a SHA-256 name).
bool IsSha256Hex(std::string_view digest);

// The digest check every Get ends with: `bytes` when they hash to `digest`,
// DATA_LOSS naming the blob otherwise.
absl::StatusOr<std::string> VerifiedBlob(const std::string& digest,
                                         std::string bytes);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_BLOB_STORE_H_
