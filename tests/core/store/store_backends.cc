#include "tests/core/store/store_backends.h"

#include <fstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_store.h"
#include "core/store/s3_blob_store.h"
#include "core/store/sqlite_store.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/swift_server.h"

namespace transeg::testing {
namespace {

// Overwrites the blob file of `digest` under a FileBlobStore's `root`.
absl::Status CorruptBlobFile(const std::filesystem::path& root,
                             const std::string& digest,
                             const std::string& bytes) {
  const std::filesystem::path path =
      root / digest.substr(0, 2) / digest.substr(2);
  if (!std::filesystem::exists(path)) {
    return absl::NotFoundError(absl::StrCat("no blob file ", path.string()));
  }
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  return absl::OkStatus();
}

class SqliteLocation final : public StoreLocation {
 public:
  absl::StatusOr<std::unique_ptr<store::Store>> Open(
      const StoreLimits& limits) override {
    return store::OpenSqliteStore(
        {.data_dir = dir_.path(),
         .max_frame_bytes = limits.max_frame_bytes,
         .max_frame_pixels = limits.max_frame_pixels});
  }
  absl::Status CorruptBlob(const std::string& digest,
                           const std::string& bytes) override {
    return CorruptBlobFile(dir_.path() / "blobs", digest, bytes);
  }

 private:
  ScopedTempDir dir_;
};

class PostgresLocation final : public StoreLocation {
 public:
  PostgresLocation(std::string conninfo, BlobLocation blobs)
      : conninfo_(std::move(conninfo)), blobs_(std::move(blobs)) {}

  absl::StatusOr<std::unique_ptr<store::Store>> Open(
      const StoreLimits& limits) override {
    absl::StatusOr<std::shared_ptr<store::BlobStore>> blobs = blobs_.open();
    if (!blobs.ok()) return blobs.status();
    return store::OpenPostgresStore(
        {.conninfo = conninfo_,
         .blobs = *std::move(blobs),
         .max_frame_bytes = limits.max_frame_bytes,
         .max_frame_pixels = limits.max_frame_pixels});
  }
  absl::Status CorruptBlob(const std::string& digest,
                           const std::string& bytes) override {
    return blobs_.corrupt(digest, bytes);
  }

 private:
  const std::string conninfo_;
  const BlobLocation blobs_;
};

}  // namespace

StoreBackend SqliteBackend() {
  return {"sqlite", []() -> absl::StatusOr<std::unique_ptr<StoreLocation>> {
            return std::make_unique<SqliteLocation>();
          }};
}

StoreBackend PostgresBackend(
    std::string name,
    std::function<absl::StatusOr<BlobLocation>()> make_blobs) {
  return {std::move(name),
          [make_blobs]() -> absl::StatusOr<std::unique_ptr<StoreLocation>> {
            absl::StatusOr<PostgresServer*> server = SharedPostgresServer();
            if (!server.ok()) return server.status();
            absl::StatusOr<std::string> conninfo = (*server)->CreateDatabase();
            if (!conninfo.ok()) return conninfo.status();
            absl::StatusOr<BlobLocation> blobs = make_blobs();
            if (!blobs.ok()) return blobs.status();
            return std::make_unique<PostgresLocation>(*std::move(conninfo),
                                                      *std::move(blobs));
          }};
}

absl::StatusOr<BlobLocation> FileBlobLocation() {
  auto dir = std::make_shared<ScopedTempDir>();
  const std::filesystem::path root = dir->path() / "blobs";
  BlobLocation location;
  location.open =
      [root]() -> absl::StatusOr<std::shared_ptr<store::BlobStore>> {
    absl::StatusOr<std::unique_ptr<store::FileBlobStore>> blobs =
        store::FileBlobStore::Open(root);
    if (!blobs.ok()) return blobs.status();
    return std::shared_ptr<store::BlobStore>(*std::move(blobs));
  };
  location.corrupt = [root](const std::string& digest,
                            const std::string& bytes) {
    return CorruptBlobFile(root, digest, bytes);
  };
  location.keep_alive = dir;
  return location;
}

// The test binary's one Swift server and its bucket, started on first use
// (from the thread that runs the tests: the servers die with the thread
// that started them) and stopped at exit.
absl::StatusOr<SwiftServer*> SharedSwiftServer() {
  static absl::StatusOr<SwiftServer*>* shared = [] {
    if (std::string missing = SwiftServer::MissingPrerequisite();
        !missing.empty()) {
      return new absl::StatusOr<SwiftServer*>(absl::NotFoundError(missing));
    }
    // Destroyed at exit after `keep` (constructed before it): the servers
    // stop before their directory goes.
    static ScopedTempDir dir;
    absl::StatusOr<std::unique_ptr<SwiftServer>> server =
        SwiftServer::Start(dir.path());
    if (!server.ok()) return new absl::StatusOr<SwiftServer*>(server.status());
    static std::unique_ptr<SwiftServer> keep = *std::move(server);
    return new absl::StatusOr<SwiftServer*>(keep.get());
  }();
  return *shared;
}

store::S3Options SwiftOptions(const SwiftServer& swift,
                              const std::string& prefix) {
  store::S3Options options;
  options.endpoint = swift.endpoint();
  options.bucket = "conformance";
  options.region = SwiftServer::kRegion;
  options.access_key_id = SwiftServer::kAccessKeyId;
  options.secret_access_key = SwiftServer::kSecretAccessKey;
  options.key_prefix = prefix;
  return options;
}

absl::StatusOr<BlobLocation> SwiftBlobLocation() {
  absl::StatusOr<SwiftServer*> swift = SharedSwiftServer();
  if (!swift.ok()) return swift.status();
  // Each location its own key prefix in one bucket.
  static int locations = 0;
  const store::S3Options options =
      SwiftOptions(**swift, absl::StrCat("location-", locations++, "/"));
  if (absl::Status created = store::S3BlobStore::CreateBucket(options);
      !created.ok()) {
    return created;
  }
  BlobLocation location;
  location.open =
      [options]() -> absl::StatusOr<std::shared_ptr<store::BlobStore>> {
    absl::StatusOr<std::unique_ptr<store::S3BlobStore>> blobs =
        store::S3BlobStore::Open(options);
    if (!blobs.ok()) return blobs.status();
    return std::shared_ptr<store::BlobStore>(*std::move(blobs));
  };
  location.corrupt = [options](const std::string& digest,
                               const std::string& bytes) {
    const SwiftServer::Answer answer = SwiftServer::SignedRequest(
        "PUT",
        absl::StrCat(options.endpoint, "/", options.bucket, "/",
                     options.key_prefix, digest),
        bytes);
    return answer.status == 200
               ? absl::OkStatus()
               : absl::InternalError(absl::StrCat("overwriting ", digest,
                                                  ": HTTP ", answer.status));
  };
  return location;
}

std::vector<StoreBackend> AllStoreBackends() {
  return {SqliteBackend(), PostgresBackend("postgres_files", FileBlobLocation),
          PostgresBackend("postgres_s3", SwiftBlobLocation)};
}

std::string BackendName(const ::testing::TestParamInfo<StoreBackend>& info) {
  return info.param.name;
}

}  // namespace transeg::testing
