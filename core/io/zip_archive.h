// File: core/io/zip_archive.h
//
// A read-only view of a ZIP archive, enough for the files torch.save writes
// since PyTorch 1.6 and for the task archives CVAT exports: the central
// directory (with ZIP64 end records and extra fields) is parsed at Open.
// Stored (uncompressed) entries are read with one pread each, in part or
// whole, CRC-32 checked on request; deflated entries (an export re-zipped
// by zip -r or a file manager, Python zipfile's ZIP_DEFLATED) only whole,
// through ReadEntryString. Layout: docs/model-formats.md, and
// docs/annotation-formats.md "ZIP archives".
#ifndef TRANSEG_CORE_IO_ZIP_ARCHIVE_H_
#define TRANSEG_CORE_IO_ZIP_ARCHIVE_H_

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/random_access_file.h"

namespace transeg::io {

// Thread-safe after Open (reads only).
class ZipArchive {
 public:
  struct Entry {
    // Compression method from the central directory (0 = stored).
    uint16_t method = 0;
    // Uncompressed size in bytes.
    uint64_t size = 0;
    // Compressed size in bytes (== size for stored entries).
    uint64_t compressed_size = 0;
    // CRC-32 of the uncompressed bytes.
    uint32_t crc32 = 0;
    // Offset of the local file header.
    uint64_t local_header_offset = 0;
  };

  // Opens `path` and parses its end-of-central-directory record(s) and
  // central directory.
  // Errors: NOT_FOUND for a missing file; INVALID_ARGUMENT when no
  // end-of-central-directory record is found (not a ZIP); DATA_LOSS when the
  // directory is truncated, malformed or points outside the file;
  // UNIMPLEMENTED for multi-disk archives.
  static absl::StatusOr<std::unique_ptr<ZipArchive>> Open(
      const std::filesystem::path& path);

  // Entries by name.
  const std::map<std::string, Entry>& entries() const { return entries_; }
  const RandomAccessFile& file() const { return *file_; }

  // Returns the absolute file offset of entry `name`'s bytes, reading its
  // local header. Errors: NOT_FOUND for an unknown name; UNIMPLEMENTED for a
  // compressed entry; DATA_LOSS for a bad local header or data running past
  // the file.
  absl::StatusOr<uint64_t> DataOffset(const std::string& name) const;

  // Reads `length` bytes at `offset` inside stored entry `name` into `dst`.
  // Errors: those of DataOffset; OUT_OF_RANGE when the range is outside the
  // entry; DATA_LOSS on a short read.
  absl::Status ReadRange(const std::string& name, uint64_t offset,
                         uint64_t length, void* dst) const;

  // Reads the whole stored entry `name` into `dst` (entry size bytes) and,
  // when `verify_crc`, checks its CRC-32 (DATA_LOSS on mismatch).
  absl::Status ReadEntry(const std::string& name, void* dst,
                         bool verify_crc) const;

  // The whole entry `name`, stored or deflated (inflated here), CRC-32
  // always checked. Errors: NOT_FOUND for an unknown name; UNIMPLEMENTED for
  // another compression method; DATA_LOSS for a bad local header, data
  // running past the file, a size DEFLATE cannot reach from the compressed
  // size, data that does not inflate to the entry's size, or a CRC mismatch.
  absl::StatusOr<std::string> ReadEntryString(const std::string& name) const;

 private:
  explicit ZipArchive(std::unique_ptr<RandomAccessFile> file)
      : file_(std::move(file)) {}
  absl::Status ParseCentralDirectory();
  // DataOffset for any compression method; the bounds check covers the
  // entry's bytes as stored in the file.
  absl::StatusOr<uint64_t> LocalDataOffset(const std::string& name) const;

  std::unique_ptr<RandomAccessFile> file_;
  std::map<std::string, Entry> entries_;
};

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_ZIP_ARCHIVE_H_
