#include "core/store/file_blob_store.h"

#include <fstream>

#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::store {
namespace {

TEST(FileBlobStoreTest, PutThenGetRoundTrips) {
  testing::ScopedTempDir dir;
  auto blobs = FileBlobStore::Open(dir.path());
  ASSERT_TRUE(blobs.ok()) << blobs.status();
  absl::StatusOr<std::string> digest = (*blobs)->Put("hello frame");
  ASSERT_TRUE(digest.ok()) << digest.status();
  EXPECT_EQ(*digest, Sha256Hex("hello frame"));
  EXPECT_TRUE((*blobs)->Contains(*digest));
  EXPECT_EQ(*(*blobs)->Get(*digest), "hello frame");
  // Same bytes again: same name, still one file.
  EXPECT_EQ(*(*blobs)->Put("hello frame"), *digest);
  EXPECT_TRUE(std::filesystem::is_regular_file((*blobs)->PathFor(*digest)));
}

TEST(FileBlobStoreTest, MissingAndMalformedDigests) {
  testing::ScopedTempDir dir;
  auto blobs = FileBlobStore::Open(dir.path());
  ASSERT_TRUE(blobs.ok());
  EXPECT_EQ((*blobs)->Get(Sha256Hex("absent")).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ((*blobs)->Get("../../etc/passwd").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE((*blobs)->Contains("zz"));
}

TEST(FileBlobStoreTest, CorruptedBlobIsDataLoss) {
  testing::ScopedTempDir dir;
  auto blobs = FileBlobStore::Open(dir.path());
  ASSERT_TRUE(blobs.ok());
  const std::string digest = *(*blobs)->Put("original bytes");
  std::ofstream((*blobs)->PathFor(digest), std::ios::binary | std::ios::trunc)
      << "tampered";
  EXPECT_EQ((*blobs)->Get(digest).status().code(), absl::StatusCode::kDataLoss);
}

TEST(FileBlobStoreTest, OpenRemovesInterruptedWrites) {
  testing::ScopedTempDir dir;
  std::filesystem::create_directories(dir.path() / "tmp");
  std::ofstream(dir.path() / "tmp" / "partial.123") << "half";
  ASSERT_TRUE(FileBlobStore::Open(dir.path()).ok());
  EXPECT_TRUE(std::filesystem::is_empty(dir.path() / "tmp"));
}

}  // namespace
}  // namespace transeg::store
