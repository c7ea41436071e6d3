// File: server/store_config.h
//
// Opens the state a server runs on from what an operator configured: the
// embedded store (SQLite + local blobs, one process) or PostgreSQL rows with
// blobs in an S3-compatible bucket (or a local directory), shared by every
// replica. Also gives the JobBoard that matches: jobs in memory for the
// embedded store, in PostgreSQL for replicas (docs/deploy.md "Replicas").
//
// Credentials never come from flag values and never reach a message: the
// PostgreSQL password from libpq's PGPASSWORD / PGPASSFILE (or the URI), S3
// keys from AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY / AWS_SESSION_TOKEN or
// an AWS shared-credentials file.
#ifndef TRANSEG_SERVER_STORE_CONFIG_H_
#define TRANSEG_SERVER_STORE_CONFIG_H_

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/io/image.h"
#include "core/store/job_board.h"
#include "core/store/s3_blob_store.h"
#include "core/store/store.h"

namespace transeg::server {

// The flags that choose the store (transeg-server --help).
struct StoreConfig {
  // --store: "sqlite:DIR", a PostgreSQL URI, or "" for the embedded store
  // in the server's data directory.
  std::string store;
  // --blobs (PostgreSQL only): "s3://BUCKET[/PREFIX]" or "file:DIR".
  std::string blobs;
  // --s3_endpoint, --s3_region: "" takes them from the environment
  // (AWS_ENDPOINT_URL_S3, AWS_ENDPOINT_URL; AWS_REGION, AWS_DEFAULT_REGION),
  // else AWS's regional endpoint and us-east-1.
  std::string s3_endpoint;
  std::string s3_region;
  // --s3_credentials_file: an AWS shared-credentials file whose [default]
  // section holds aws_access_key_id, aws_secret_access_key and optionally
  // aws_session_token; "" takes the keys from the environment.
  std::filesystem::path s3_credentials_file;
};

// What every store enforces on uploads (ServerOptions).
struct UploadLimits {
  int64_t max_frame_bytes = int64_t{32} << 20;
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
};

// Reads an environment variable; nullptr when unset. std::getenv in the
// server, a map in tests.
using EnvironmentLookup = std::function<const char*(const char* name)>;

struct OpenedStore {
  std::unique_ptr<store::Store> store;
  std::unique_ptr<store::JobBoard> jobs;
  // Where the state lives, for the start line: never holds a password.
  std::string description;
  // Whether several servers may share it (PostgreSQL).
  bool shared = false;
};

// The S3 options of `config` for `bucket` / `prefix`, with the endpoint,
// region and keys resolved from the flags, the credentials file and `env`.
// Errors: INVALID_ARGUMENT when no keys are found (naming where they were
// looked for) or the credentials file lacks one; NOT_FOUND / INTERNAL for a
// credentials file that cannot be read. Messages never hold a key.
absl::StatusOr<store::S3Options> ResolveS3Options(const StoreConfig& config,
                                                  const std::string& bucket,
                                                  const std::string& prefix,
                                                  const EnvironmentLookup& env);

// Opens the store and job board of `config`; `data_dir` is the embedded
// store's directory when config.store is "".
// Errors: INVALID_ARGUMENT for a bad --store / --blobs (or --blobs with
// SQLite, or PostgreSQL without --blobs); what opening the store, the
// bucket or the board returns (UNAVAILABLE when PostgreSQL or the object
// store cannot be reached, naming them without credentials).
absl::StatusOr<OpenedStore> OpenConfiguredStore(
    const StoreConfig& config, const std::filesystem::path& data_dir,
    const UploadLimits& limits, const EnvironmentLookup& env);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_STORE_CONFIG_H_
