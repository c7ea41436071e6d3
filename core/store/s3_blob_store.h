// File: core/store/s3_blob_store.h
//
// The replicated BlobStore: objects in an S3-compatible bucket (AWS S3,
// MinIO, Ceph RGW, OpenStack Swift's s3api). A blob is the object
// <key_prefix><digest>, addressed path-style as
// <endpoint>/<bucket>/<key_prefix><digest>, which every such service
// accepts (virtual-host style needs DNS per bucket and Swift lacks it).
//
// Requests are signed with AWS Signature Version 4 by libcurl
// (CURLOPT_AWS_SIGV4); the payload's SHA-256 goes in x-amz-content-sha256,
// so the service itself refuses bytes damaged on the way (BadDigest).
//
// Durability: Put returns OK only when the service answered 200 to the PUT.
// S3, MinIO, Ceph and Swift acknowledge a PUT only once the object is
// written to disk (Swift: after fsync of the file and its directory on a
// quorum of replicas), so a digest recorded after Put is backed by durable
// bytes. The bucket's own replication and versioning are the service's
// business and are not configured here.
//
// Credentials (access key id, secret, session token) never appear in a
// Status message or in Location(): messages carry only the S3 error code and
// the service's text, scrubbed of the credentials as well.
//
// Example:
//   S3Options options;
//   options.endpoint = "https://s3.eu-west-1.amazonaws.com";
//   options.region = "eu-west-1";
//   options.bucket = "transeg-frames";
//   options.access_key_id = ...; options.secret_access_key = ...;
//   TRANSEG_ASSIGN_OR_RETURN(auto blobs, S3BlobStore::Open(options));
//   TRANSEG_ASSIGN_OR_RETURN(std::string digest, blobs->Put(jpeg_bytes));
#ifndef TRANSEG_CORE_STORE_S3_BLOB_STORE_H_
#define TRANSEG_CORE_STORE_S3_BLOB_STORE_H_

#include <memory>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/store/blob_store.h"

namespace transeg::store {

struct S3Options {
  // Scheme and authority of the service, no path and no user:password@:
  // "http://127.0.0.1:8080", "https://s3.eu-west-1.amazonaws.com". A
  // trailing '/' is ignored.
  std::string endpoint;
  // Bucket name: 3-63 characters of [a-z0-9.-], starting and ending with a
  // letter or digit (the S3 naming rules).
  std::string bucket;
  // Region in the signature's scope; must be the bucket's region on AWS.
  // Swift's s3api checks it against its `location` setting.
  // Default: "us-east-1".
  std::string region = "us-east-1";
  // Credentials. Both required (anonymous access is not supported).
  std::string access_key_id;
  std::string secret_access_key;
  // Temporary credentials (AWS STS) only, sent as x-amz-security-token.
  // Default: none.
  std::string session_token;
  // Prepended to every object key, e.g. "blobs/": at most 256 characters of
  // [A-Za-z0-9._/-] (characters that need no URL encoding, so the signed
  // path is the sent path). Default: none.
  std::string key_prefix;
  // Limit on one request, connecting included, in milliseconds (> 0).
  // Default: 30000.
  int timeout_ms = 30000;
};

class S3BlobStore final : public BlobStore {
 public:
  // Validates `options` and checks that the bucket exists and that the
  // credentials may list it (a zero-key listing: a HEAD would answer a
  // failure without the S3 error code, and needs the same permission).
  // Errors (never naming a credential):
  //   INVALID_ARGUMENT: an option is malformed (the message names it);
  //   NOT_FOUND: the bucket does not exist (names the bucket);
  //   UNAVAILABLE: the endpoint cannot be reached (connection refused,
  //     timeout, DNS, TLS handshake) or answers 500/503 (names it);
  //   PERMISSION_DENIED: 401/403, with the S3 error code
  //     (SignatureDoesNotMatch, InvalidAccessKeyId, AccessDenied, ...);
  //   INTERNAL: any other answer, with its HTTP status and S3 error code.
  static absl::StatusOr<std::unique_ptr<S3BlobStore>> Open(
      const S3Options& options);

  // Creates options.bucket (in options.region). OK when it is created or
  // already exists and belongs to these credentials. For tests and
  // operators; the service never calls it.
  // Errors: as Open's, and ALREADY_EXISTS when another account owns the
  // name.
  static absl::Status CreateBucket(const S3Options& options);

  ~S3BlobStore() override;
  S3BlobStore(const S3BlobStore&) = delete;
  S3BlobStore& operator=(const S3BlobStore&) = delete;

  // BlobStore (blob_store.h). Put first asks (HEAD) whether the object
  // exists and then does nothing; otherwise it PUTs the bytes. Besides
  // the interface's codes: PERMISSION_DENIED as Open's; NOT_FOUND when the
  // bucket has disappeared; RESOURCE_EXHAUSTED is HTTP 507, 413,
  // EntityTooLarge or a quota error code; UNAVAILABLE also covers 500, 502,
  // 503 (SlowDown) and 504. Messages name the bucket and the endpoint.
  absl::StatusOr<std::string> Put(std::string_view bytes) override;
  absl::StatusOr<std::string> Get(const std::string& digest) const override;
  // "s3://<bucket>/<key_prefix> at <endpoint>".
  std::string Location() const override;

 private:
  class Client;
  explicit S3BlobStore(std::unique_ptr<Client> client);

  const std::unique_ptr<Client> client_;  // thread-safe
};

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_S3_BLOB_STORE_H_
