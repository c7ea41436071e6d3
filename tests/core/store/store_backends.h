// File: tests/core/store/store_backends.h
//
// The Store implementations that the backend-parameterized suites
// (store_conformance_test, store_crash_test) run every test against:
//   sqlite          OpenSqliteStore in a temporary directory;
//   postgres_files  OpenPostgresStore on a fresh database of the test
//                   binary's PostgreSQL server (postgres_server.h), its
//                   blobs in a FileBlobStore in a temporary directory;
//   postgres_s3     the same over an S3BlobStore: its own key prefix in a
//                   bucket of the test binary's Swift (swift_server.h).
// A back end makes fresh, empty store locations; a test takes one and opens
// it as often as it likes: again after closing (a server restart), or twice
// at once (two replicas).
//
// Adding one is a few lines: a factory beside SqliteBackend() below, its
// entry in AllStoreBackends(), and its name in TRANSEG_STORE_BACKENDS
// (tests/core/store/CMakeLists.txt), which gives it its ctest entries. A
// PostgreSQL store over other blobs is PostgresBackend(name, blobs) with a
// BlobLocation factory, as "postgres_s3" is over the S3 blob store.
#ifndef TRANSEG_TESTS_CORE_STORE_STORE_BACKENDS_H_
#define TRANSEG_TESTS_CORE_STORE_STORE_BACKENDS_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/image.h"
#include "core/store/blob_store.h"
#include "core/store/store.h"
#include "gtest/gtest.h"

namespace transeg::testing {

// What a test may set when it opens a store.
struct StoreLimits {
  int64_t max_frame_bytes = int64_t{64} << 20;
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
};

// One fresh, empty place for a store, removed when destroyed.
class StoreLocation {
 public:
  virtual ~StoreLocation() = default;

  // Opens a new store instance on this location. Instances opened earlier
  // may still be open: they then share it as replicas (or two processes on
  // one data directory) would. Safe to call in a forked child.
  virtual absl::StatusOr<std::unique_ptr<store::Store>> Open(
      const StoreLimits& limits = {}) = 0;

  // Replaces the stored content of blob `digest` by `bytes`, as a bad disk
  // or a careless operator would, for DATA_LOSS tests.
  virtual absl::Status CorruptBlob(const std::string& digest,
                                   const std::string& bytes) = 0;
};

struct StoreBackend {
  // The test-name suffix: lowercase letters, digits and '_'.
  std::string name;
  // A fresh location. Errors: NOT_FOUND when the back end's service is not
  // installed (the test then skips, naming it); anything else fails the test.
  std::function<absl::StatusOr<std::unique_ptr<StoreLocation>>()> make_location;
};

// Test names and failure messages show the back end by name.
inline void PrintTo(const StoreBackend& backend, std::ostream* os) {
  *os << backend.name;
}

// Where the blobs of one PostgreSQL store location live.
struct BlobLocation {
  // Opens the blobs; each store instance opens its own, as each replica
  // would.
  std::function<absl::StatusOr<std::shared_ptr<store::BlobStore>>()> open;
  // As StoreLocation::CorruptBlob.
  std::function<absl::Status(const std::string& digest,
                             const std::string& bytes)>
      corrupt;
  // Whatever must live as long as the location (a temporary directory).
  std::shared_ptr<void> keep_alive;
};

StoreBackend SqliteBackend();

// PostgresStores, each location a new database on the shared server with
// the blobs `make_blobs` makes.
StoreBackend PostgresBackend(
    std::string name, std::function<absl::StatusOr<BlobLocation>()> make_blobs);

// FileBlobStores in a new temporary directory.
absl::StatusOr<BlobLocation> FileBlobLocation();

// Every back end, in test order.
std::vector<StoreBackend> AllStoreBackends();

// For INSTANTIATE_TEST_SUITE_P: the back end's name.
std::string BackendName(const ::testing::TestParamInfo<StoreBackend>& info);

}  // namespace transeg::testing

#endif  // TRANSEG_TESTS_CORE_STORE_STORE_BACKENDS_H_
