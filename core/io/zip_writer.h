// File: core/io/zip_writer.h
//
// Writes a ZIP archive that ZipArchive, Python's zipfile, unzip and CVAT's
// importer read: each entry raw-DEFLATEd (zlib's default level) when that
// makes it smaller, else stored (JPEG and PNG frames stay stored), with its
// CRC-32, then the central directory and the end record (the records
// ZipArchive parses; docs/annotation-formats.md "ZIP archives").
//
// Every entry carries the same timestamp, 1980-01-01 00:00 (the format's
// earliest), so the same entries in the same order give the same bytes.
// There is no ZIP64: an archive past 4 GiB or 65535 entries is refused.
//
// Example:
//   TRANSEG_ASSIGN_OR_RETURN(auto zip, ZipWriter::Create("task.zip"));
//   TRANSEG_RETURN_IF_ERROR(zip->Add("labelmap.txt", text));
//   TRANSEG_RETURN_IF_ERROR(zip->Finish());
#ifndef TRANSEG_CORE_IO_ZIP_WRITER_H_
#define TRANSEG_CORE_IO_ZIP_WRITER_H_

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace transeg::io {

// Not thread-safe: one writer, one thread.
class ZipWriter {
 public:
  // Starts writing `path`. The bytes go to "<path>.partial", renamed to
  // `path` by Finish, so a run that fails half-way leaves no truncated
  // archive under the final name.
  // Errors: INTERNAL when the file cannot be created.
  static absl::StatusOr<std::unique_ptr<ZipWriter>> Create(
      const std::filesystem::path& path);

  // Removes the partial file when Finish was not reached or failed.
  ~ZipWriter();
  ZipWriter(const ZipWriter&) = delete;
  ZipWriter& operator=(const ZipWriter&) = delete;

  // Appends entry `name` ('/'-separated, as the archive spells it) holding
  // `bytes`.
  // Errors: INVALID_ARGUMENT for an empty name, one starting with '/', or a
  // name already added; UNIMPLEMENTED when the archive would pass 4 GiB or
  // 65535 entries (ZIP64); FAILED_PRECONDITION after Finish; INTERNAL on a
  // write or compression failure.
  absl::Status Add(const std::string& name, std::string_view bytes);

  // Writes the central directory and end record, flushes, and renames the
  // partial file to the final path.
  // Errors: FAILED_PRECONDITION when called twice; UNIMPLEMENTED as Add;
  // INTERNAL on a write or rename failure.
  absl::Status Finish();

 private:
  ZipWriter(std::filesystem::path path, std::filesystem::path partial,
            std::ofstream out)
      : path_(std::move(path)),
        partial_(std::move(partial)),
        out_(std::move(out)) {}
  absl::Status Write(std::string_view bytes);

  std::filesystem::path path_;
  std::filesystem::path partial_;
  std::ofstream out_;
  // Bytes written so far: the next local header's offset.
  uint64_t offset_ = 0;
  // The central directory, one record per entry, written by Finish.
  std::string directory_;
  std::set<std::string> names_;
  bool finished_ = false;
};

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_ZIP_WRITER_H_
