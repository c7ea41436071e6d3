#include "core/io/file.h"

#include <filesystem>
#include <string>

#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::io {
namespace {

TEST(ReadFileBytesTest, MissingFileIsNotFound) {
  const absl::StatusOr<std::string> bytes = ReadFileBytes("/nonexistent/x");
  EXPECT_EQ(bytes.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(bytes.status().message().find("/nonexistent/x"),
            absl::string_view::npos);
}

TEST(WriteFileBytesTest, WritesExactlyAndNamesAnUnwritablePath) {
  testing::ScopedTempDir dir;
  const std::string bytes("a\0b\xff", 4);
  ASSERT_TRUE(WriteFileBytes(dir.path() / "f.bin", bytes).ok());
  ASSERT_TRUE(WriteFileBytes(dir.path() / "f.bin", bytes).ok());  // replaces
  EXPECT_EQ(*ReadFileBytes(dir.path() / "f.bin"), bytes);
  const absl::Status status =
      WriteFileBytes(dir.path() / "missing" / "f.bin", bytes);
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal);
  EXPECT_NE(status.message().find("missing/f.bin"), absl::string_view::npos)
      << status;
}

TEST(CreateDirectoriesTest, CreatesParentsKeepsExistingAndNamesAFailure) {
  testing::ScopedTempDir dir;
  const std::filesystem::path nested = dir.path() / "a" / "b" / "c";
  ASSERT_TRUE(CreateDirectories(nested).ok());
  EXPECT_TRUE(std::filesystem::is_directory(nested));
  EXPECT_TRUE(CreateDirectories(nested).ok());  // Already there.
  // A plain file where a folder must go.
  ASSERT_TRUE(WriteFileBytes(dir.path() / "file", "x").ok());
  const absl::Status status = CreateDirectories(dir.path() / "file" / "sub");
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal);
  EXPECT_NE(status.message().find("cannot create " +
                                  (dir.path() / "file" / "sub").string()),
            absl::string_view::npos)
      << status;
}

}  // namespace
}  // namespace transeg::io
