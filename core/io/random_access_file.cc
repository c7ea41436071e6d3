#include "core/io/random_access_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace transeg::io {

absl::StatusOr<std::unique_ptr<RandomAccessFile>> RandomAccessFile::Open(
    const std::filesystem::path& path) {
  const std::string name = path.string();
  const int fd = ::open(name.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) {
      return absl::NotFoundError(absl::StrCat(name, ": no such file"));
    }
    return absl::InternalError(
        absl::StrCat(name, ": cannot open: ", std::strerror(err)));
  }
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return absl::InternalError(
        absl::StrCat(name, ": cannot stat: ", std::strerror(err)));
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": not a regular file"));
  }
  return std::unique_ptr<RandomAccessFile>(
      new RandomAccessFile(fd, static_cast<uint64_t>(st.st_size), name));
}

RandomAccessFile::~RandomAccessFile() { ::close(fd_); }

absl::Status RandomAccessFile::ReadAt(uint64_t offset, uint64_t length,
                                      void* dst,
                                      const std::string& what) const {
  if (offset > size_ || length > size_ - offset) {
    return absl::DataLossError(absl::StrCat(
        path_, ": ", what, " needs bytes [", offset, ", ", offset + length,
        ") but the file has ", size_, " bytes (truncated?)"));
  }
  char* out = static_cast<char*>(dst);
  while (length > 0) {
    const ssize_t n = ::pread(fd_, out, length, static_cast<off_t>(offset));
    if (n < 0) {
      if (errno == EINTR) continue;
      return absl::InternalError(
          absl::StrCat(path_, ": reading ", what, ": ", std::strerror(errno)));
    }
    if (n == 0) {
      return absl::DataLossError(
          absl::StrCat(path_, ": ", what, ": file shrank while reading"));
    }
    out += n;
    offset += static_cast<uint64_t>(n);
    length -= static_cast<uint64_t>(n);
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> RandomAccessFile::ReadString(
    uint64_t offset, uint64_t length, const std::string& what) const {
  if (offset > size_ || length > size_ - offset) {
    // Checked before allocating so a corrupt length cannot ask for terabytes.
    return ReadAt(offset, length, nullptr, what);
  }
  std::string bytes(length, '\0');
  absl::Status status = ReadAt(offset, length, bytes.data(), what);
  if (!status.ok()) return status;
  return bytes;
}

absl::Status WithPath(const absl::Status& status, const std::string& path) {
  const std::string message(status.message());
  const std::string prefix = absl::StrCat(path, ": ");
  if (status.ok() || message.starts_with(prefix)) return status;
  return absl::Status(status.code(), absl::StrCat(prefix, message));
}

}  // namespace transeg::io
