// File: core/store/store_location.h
//
// Where a server keeps its state, as an operator writes it on the command
// line (docs/deploy.md "Store locations"):
//   --store sqlite:DIR                 the embedded store (the default)
//   --store postgres://USER@HOST:PORT/DB?sslmode=...   rows in PostgreSQL
//           (postgresql:// too; any libpq connection URI), with
//   --blobs s3://BUCKET[/PREFIX]       frame and mask bytes in a bucket, or
//   --blobs file:DIR                   in a local directory (one machine).
// A password may be in the URI, but PGPASSWORD / PGPASSFILE (read by libpq)
// keep it off the command line; messages only ever show Redacted().
#ifndef TRANSEG_CORE_STORE_STORE_LOCATION_H_
#define TRANSEG_CORE_STORE_STORE_LOCATION_H_

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace transeg::store {

struct StoreLocation {
  enum class Kind { kSqlite, kPostgres };
  Kind kind = Kind::kSqlite;
  // kSqlite: the data directory.
  std::filesystem::path sqlite_dir;
  // kPostgres: the libpq connection URI as given (may hold a password).
  std::string postgres_uri;
  // The location for messages and logs: the URI without its password.
  std::string Redacted() const;
};

struct BlobLocation {
  enum class Kind { kS3, kFile };
  Kind kind = Kind::kS3;
  // kS3: the bucket and the key prefix ("" or ending in '/').
  std::string bucket;
  std::string prefix;
  // kFile: the directory.
  std::filesystem::path dir;
  // "s3://bucket/prefix" or "file:/dir".
  std::string ToString() const;
};

// Parses a --store value. Errors: INVALID_ARGUMENT naming what is wrong (an
// unknown scheme, an empty directory, a URI without host or database);
// the password is never part of a message.
absl::StatusOr<StoreLocation> ParseStoreLocation(absl::string_view spec);

// Parses a --blobs value. Errors: INVALID_ARGUMENT (unknown scheme, a bucket
// name S3 would refuse: 3-63 of [a-z0-9.-], starting and ending with a
// letter or digit).
absl::StatusOr<BlobLocation> ParseBlobLocation(absl::string_view spec);

// `uri` with the password of its userinfo (postgres://user:PASSWORD@host)
// and any password= query parameter replaced by "***".
std::string RedactPostgresUri(absl::string_view uri);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_STORE_LOCATION_H_
