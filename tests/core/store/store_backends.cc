#include "tests/core/store/store_backends.h"

#include <fstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_store.h"
#include "core/store/sqlite_store.h"
#include "tests/testing/postgres_server.h"
#include "tests/testing/sample_data.h"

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

std::vector<StoreBackend> AllStoreBackends() {
  return {
      SqliteBackend(), PostgresBackend("postgres_files", FileBlobLocation),
      // postgres_s3 (PostgresStore over the S3 blob store, against
      // tests/testing/swift_server.h) goes here once s3_blob_store.h lands:
      //   PostgresBackend("postgres_s3", SwiftBlobLocation),
  };
}

std::string BackendName(const ::testing::TestParamInfo<StoreBackend>& info) {
  return info.param.name;
}

}  // namespace transeg::testing
