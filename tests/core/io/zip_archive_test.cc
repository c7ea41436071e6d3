// The ZIP reader and writer against each other and against Python's
// zipfile (an independent implementation, run when /usr/bin/python3 is
// there): deflated entries (a re-zipped export), stored ones (CVAT's own
// make_zip_archive stores), determinism, and the corruptions the reader
// must refuse without crashing.
#include "core/io/zip_archive.h"

#include <cstdio>
#include <filesystem>
#include <random>
#include <string>

#include "core/io/zip_writer.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/core/io/corrupt_files.h"
#include "tests/testing/sample_data.h"

namespace transeg::io {
namespace {

namespace fs = std::filesystem;
using testing::FileBytes;
using ::testing::HasSubstr;
using testing::TruncationLengths;
using testing::WriteBytes;

constexpr char kPython[] = "/usr/bin/python3";

std::string Compressible() {
  std::string text;
  for (int i = 0; i < 400; ++i) text += "grass:0,102,0::\n";
  return text;
}

std::string RandomBytes(size_t n) {
  std::mt19937 rng(7);
  std::string bytes(n, '\0');
  for (char& c : bytes) c = static_cast<char>(rng() & 0xFF);
  return bytes;
}

// Writes labelmap.txt (deflates), a random "frame" (stays stored), a nested
// mask and a UTF-8 name into `path`.
void WriteSample(const fs::path& path) {
  absl::StatusOr<std::unique_ptr<ZipWriter>> zip = ZipWriter::Create(path);
  ASSERT_TRUE(zip.ok()) << zip.status();
  ASSERT_TRUE((*zip)->Add("labelmap.txt", Compressible()).ok());
  ASSERT_TRUE(
      (*zip)->Add("JPEGImages/creek_000001.jpg", RandomBytes(5000)).ok());
  ASSERT_TRUE(
      (*zip)->Add("SegmentationClass/JPEGImages/creek_000001.png", "").ok());
  ASSERT_TRUE((*zip)->Add("JPEGImages/pr\xC3\xA9_000002.jpg", "x").ok());
  ASSERT_TRUE((*zip)->Finish().ok());
}

TEST(ZipWriterTest, WhatItWritesReadsBackDeflatedAndStored) {
  transeg::testing::ScopedTempDir tmp;
  const fs::path path = tmp.path() / "task.zip";
  ASSERT_NO_FATAL_FAILURE(WriteSample(path));
  EXPECT_FALSE(fs::exists(tmp.path() / "task.zip.partial"));
  absl::StatusOr<std::unique_ptr<ZipArchive>> zip = ZipArchive::Open(path);
  ASSERT_TRUE(zip.ok()) << zip.status();
  const auto& entries = (*zip)->entries();
  ASSERT_EQ(entries.size(), 4u);
  EXPECT_EQ(entries.at("labelmap.txt").method, 8);
  EXPECT_LT(entries.at("labelmap.txt").compressed_size,
            entries.at("labelmap.txt").size / 10);
  EXPECT_EQ(entries.at("JPEGImages/creek_000001.jpg").method, 0);
  EXPECT_EQ(*(*zip)->ReadEntryString("labelmap.txt"), Compressible());
  EXPECT_EQ(*(*zip)->ReadEntryString("JPEGImages/creek_000001.jpg"),
            RandomBytes(5000));
  EXPECT_EQ(
      *(*zip)->ReadEntryString("SegmentationClass/JPEGImages/creek_000001.png"),
      "");
  EXPECT_EQ(*(*zip)->ReadEntryString("JPEGImages/pr\xC3\xA9_000002.jpg"), "x");
  // Random access stays for stored entries only, as torch storages need.
  EXPECT_EQ((*zip)->DataOffset("labelmap.txt").status().code(),
            absl::StatusCode::kUnimplemented);
  EXPECT_TRUE((*zip)->DataOffset("JPEGImages/creek_000001.jpg").ok());

  // Nothing run-dependent: the same entries give the same bytes.
  ASSERT_NO_FATAL_FAILURE(WriteSample(tmp.path() / "again.zip"));
  EXPECT_EQ(FileBytes(tmp.path() / "again.zip"), FileBytes(path));
}

TEST(ZipWriterTest, RefusesBadNamesAndLeavesNothingWhenNotFinished) {
  transeg::testing::ScopedTempDir tmp;
  const fs::path path = tmp.path() / "out.zip";
  {
    absl::StatusOr<std::unique_ptr<ZipWriter>> zip = ZipWriter::Create(path);
    ASSERT_TRUE(zip.ok()) << zip.status();
    ASSERT_TRUE((*zip)->Add("a.txt", "a").ok());
    const absl::Status twice = (*zip)->Add("a.txt", "b");
    EXPECT_EQ(twice.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(twice.message(), HasSubstr("a.txt added twice"));
    EXPECT_EQ((*zip)->Add("", "b").code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ((*zip)->Add("/etc/x", "b").code(),
              absl::StatusCode::kInvalidArgument);
    EXPECT_TRUE(fs::exists(tmp.path() / "out.zip.partial"));
  }
  // Dropped before Finish: neither the archive nor the partial file remains.
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(tmp.path() / "out.zip.partial"));

  absl::StatusOr<std::unique_ptr<ZipWriter>> zip = ZipWriter::Create(path);
  ASSERT_TRUE(zip.ok());
  ASSERT_TRUE((*zip)->Finish().ok());
  EXPECT_EQ((*zip)->Add("late.txt", "x").code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*zip)->Finish().code(), absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<std::unique_ptr<ZipArchive>> empty = ZipArchive::Open(path);
  ASSERT_TRUE(empty.ok()) << empty.status();
  EXPECT_TRUE((*empty)->entries().empty());

  EXPECT_EQ(ZipWriter::Create(tmp.path() / "no/such/dir/x.zip").status().code(),
            absl::StatusCode::kInternal);
}

// Runs `script` with /usr/bin/python3 (arguments: the paths), returning its
// exit status.
int RunPython(const std::string& script, const fs::path& a, const fs::path& b) {
  const fs::path file = a.parent_path() / "check.py";
  WriteBytes(file, script);
  const std::string command = std::string(kPython) + " " + file.string() + " " +
                              a.string() + " " + b.string();
  return std::system(command.c_str());
}

TEST(ZipWriterTest, PythonZipfileAgreesBothWays) {
  if (!fs::exists(kPython)) GTEST_SKIP() << kPython << " is not installed";
  transeg::testing::ScopedTempDir tmp;
  const fs::path ours = tmp.path() / "ours.zip";
  const fs::path theirs = tmp.path() / "theirs.zip";
  ASSERT_NO_FATAL_FAILURE(WriteSample(ours));
  WriteBytes(tmp.path() / "labelmap.txt", Compressible());
  // Python checks every CRC of ours and the bytes of two entries, then
  // writes a deflated archive (zipfile, ZIP_DEFLATED) with a directory
  // entry, as `zip -r` would.
  const std::string script = R"(import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as z:
    assert z.testzip() is None
    assert z.read('labelmap.txt') == open(sys.argv[1].replace('ours.zip', 'labelmap.txt'), 'rb').read()
    assert len(z.read('JPEGImages/creek_000001.jpg')) == 5000
    assert 'JPEGImages/pr\u00e9_000002.jpg' in z.namelist()
with zipfile.ZipFile(sys.argv[2], 'w', zipfile.ZIP_DEFLATED) as z:
    z.writestr('SegmentationClass/', '')
    z.writestr('labelmap.txt', open(sys.argv[1].replace('ours.zip', 'labelmap.txt'), 'rb').read())
    z.writestr('SegmentationClass/a_000001.png', b'\x89PNG' + bytes(range(256)) * 4)
)";
  ASSERT_EQ(RunPython(script, ours, theirs), 0);
  absl::StatusOr<std::unique_ptr<ZipArchive>> zip = ZipArchive::Open(theirs);
  ASSERT_TRUE(zip.ok()) << zip.status();
  EXPECT_EQ((*zip)->entries().at("labelmap.txt").method, 8);
  EXPECT_EQ(*(*zip)->ReadEntryString("labelmap.txt"), Compressible());
  std::string png = "\x89PNG";
  for (int k = 0; k < 4; ++k) {
    for (int i = 0; i < 256; ++i) png.push_back(static_cast<char>(i));
  }
  EXPECT_EQ(*(*zip)->ReadEntryString("SegmentationClass/a_000001.png"), png);
}

TEST(ZipArchiveTest, CorruptDeflatedEntriesAreDataLoss) {
  transeg::testing::ScopedTempDir tmp;
  const fs::path path = tmp.path() / "one.zip";
  {
    absl::StatusOr<std::unique_ptr<ZipWriter>> zip = ZipWriter::Create(path);
    ASSERT_TRUE(zip.ok());
    ASSERT_TRUE((*zip)->Add("labelmap.txt", Compressible()).ok());
    ASSERT_TRUE((*zip)->Finish().ok());
  }
  const std::string good = FileBytes(path);
  const size_t data_at = 30 + std::string("labelmap.txt").size();
  const fs::path bad = tmp.path() / "bad.zip";
  const auto read = [&](const std::string& bytes) {
    WriteBytes(bad, bytes);
    absl::StatusOr<std::unique_ptr<ZipArchive>> zip = ZipArchive::Open(bad);
    if (!zip.ok()) return zip.status();
    return (*zip)->ReadEntryString("labelmap.txt").status();
  };
  ASSERT_TRUE(read(good).ok());

  // A flipped bit in the compressed data: it no longer inflates, or its CRC
  // fails.
  std::string flipped = good;
  flipped[data_at + 10] ^= 0x10;
  const absl::Status f = read(flipped);
  EXPECT_EQ(f.code(), absl::StatusCode::kDataLoss) << f;
  // A central directory claiming 3 GB from a few bytes is refused before
  // anything is allocated.
  std::string huge = good;
  const size_t central = good.find("PK\x01\x02");
  ASSERT_NE(central, std::string::npos);
  huge.replace(central + 24, 4, "\x00\x00\x00\xB0", 4);
  const absl::Status h = read(huge);
  EXPECT_EQ(h.code(), absl::StatusCode::kDataLoss) << h;
  EXPECT_THAT(h.message(), HasSubstr("claims"));
  // An unknown method (12, bzip2) is UNIMPLEMENTED.
  std::string bzip2 = good;
  bzip2[central + 10] = 12;
  EXPECT_EQ(read(bzip2).code(), absl::StatusCode::kUnimplemented);
  // Every truncation fails cleanly.
  for (size_t n : TruncationLengths(good.size())) {
    EXPECT_FALSE(read(good.substr(0, n)).ok()) << n;
  }
}

}  // namespace
}  // namespace transeg::io
