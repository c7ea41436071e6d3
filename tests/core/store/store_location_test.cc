#include "core/store/store_location.h"

#include "gtest/gtest.h"

namespace transeg::store {
namespace {

TEST(StoreLocationTest, Sqlite) {
  absl::StatusOr<StoreLocation> s = ParseStoreLocation("sqlite:/var/lib/x");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->kind, StoreLocation::Kind::kSqlite);
  EXPECT_EQ(s->sqlite_dir, "/var/lib/x");
  EXPECT_EQ(s->Redacted(), "sqlite:/var/lib/x");
  EXPECT_EQ(ParseStoreLocation("sqlite:").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(StoreLocationTest, PostgresNeverShowsThePassword) {
  absl::StatusOr<StoreLocation> s = ParseStoreLocation(
      "postgres://transeg:s3cret@db.example:5432/transeg?sslmode=require");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->kind, StoreLocation::Kind::kPostgres);
  EXPECT_EQ(
      s->postgres_uri,
      "postgres://transeg:s3cret@db.example:5432/transeg?sslmode=require");
  EXPECT_EQ(s->Redacted(),
            "postgres://transeg:***@db.example:5432/transeg?sslmode=require");
  EXPECT_EQ(RedactPostgresUri("postgresql://u@h/db?password=pw&sslmode=x"),
            "postgresql://u@h/db?password=***&sslmode=x");
  EXPECT_EQ(RedactPostgresUri("postgresql://u@h/db"), "postgresql://u@h/db");

  absl::StatusOr<StoreLocation> no_db =
      ParseStoreLocation("postgresql://u:hunter2@h:5432");
  EXPECT_EQ(no_db.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(no_db.status().message().find("hunter2"), std::string::npos)
      << no_db.status();
  absl::StatusOr<StoreLocation> unknown =
      ParseStoreLocation("mysql://u:hunter2@h/db");
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(unknown.status().message().find("hunter2"), std::string::npos)
      << unknown.status();
}

TEST(StoreLocationTest, Blobs) {
  absl::StatusOr<BlobLocation> s3 = ParseBlobLocation("s3://frames/fleet-a");
  ASSERT_TRUE(s3.ok()) << s3.status();
  EXPECT_EQ(s3->kind, BlobLocation::Kind::kS3);
  EXPECT_EQ(s3->bucket, "frames");
  EXPECT_EQ(s3->prefix, "fleet-a/");
  EXPECT_EQ(s3->ToString(), "s3://frames/fleet-a/");
  EXPECT_EQ(ParseBlobLocation("s3://frames")->prefix, "");
  absl::StatusOr<BlobLocation> file = ParseBlobLocation("file:/srv/blobs");
  ASSERT_TRUE(file.ok());
  EXPECT_EQ(file->dir, "/srv/blobs");
  for (const char* bad :
       {"s3://", "s3://ab", "s3://Upper", "s3://-x-", "gs://bucket", "file:"}) {
    EXPECT_EQ(ParseBlobLocation(bad).status().code(),
              absl::StatusCode::kInvalidArgument)
        << bad;
  }
}

}  // namespace
}  // namespace transeg::store
