// File: core/io/random_access_file.h
//
// A read-only file read at explicit offsets (pread), so that weight readers
// fetch each tensor with one system call straight into its destination and
// never hold the whole file in memory.
#ifndef TRANSEG_CORE_IO_RANDOM_ACCESS_FILE_H_
#define TRANSEG_CORE_IO_RANDOM_ACCESS_FILE_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace transeg::io {

// Thread-safe: ReadAt does not move a shared file position.
class RandomAccessFile {
 public:
  // Opens `path` for reading.
  // Errors: NOT_FOUND when it does not exist, INVALID_ARGUMENT when it is a
  // directory, INTERNAL when it cannot be opened or stat'ed.
  static absl::StatusOr<std::unique_ptr<RandomAccessFile>> Open(
      const std::filesystem::path& path);

  ~RandomAccessFile();
  RandomAccessFile(const RandomAccessFile&) = delete;
  RandomAccessFile& operator=(const RandomAccessFile&) = delete;

  // File size in bytes at Open time.
  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

  // Reads exactly `length` bytes at `offset` into `dst`.
  // Errors: DATA_LOSS (naming `what` and the path) when [offset,
  // offset+length) is not inside the file; INTERNAL on an I/O error.
  absl::Status ReadAt(uint64_t offset, uint64_t length, void* dst,
                      const std::string& what) const;

  // ReadAt into a new string.
  absl::StatusOr<std::string> ReadString(uint64_t offset, uint64_t length,
                                         const std::string& what) const;

 private:
  RandomAccessFile(int fd, uint64_t size, std::string path)
      : fd_(fd), size_(size), path_(std::move(path)) {}

  int fd_;
  uint64_t size_;
  std::string path_;
};

// Returns `status` with its message prefixed by "<path>: " unless it already
// starts with it (RandomAccessFile's own messages do); OK stays OK.
absl::Status WithPath(const absl::Status& status, const std::string& path);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_RANDOM_ACCESS_FILE_H_
