#include "core/store/file_blob_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <system_error>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// A full file system (or quota) is RESOURCE_EXHAUSTED, so that clients see
// "no room" rather than a server fault; the path names the data directory
// an operator has to grow. Anything else is INTERNAL.
absl::Status IoError(const std::string& what, const std::filesystem::path& path,
                     int error) {
  const std::string message =
      absl::StrCat(what, " ", path.string(), ": ", std::strerror(error));
  if (error == ENOSPC || error == EDQUOT) {
    return absl::ResourceExhaustedError(
        absl::StrCat("no space left for the store: ", message));
  }
  return absl::InternalError(message);
}

absl::Status ErrnoError(const std::string& what,
                        const std::filesystem::path& path) {
  return IoError(what, path, errno);
}

// Writes all of `bytes` to `fd`, retrying short writes and EINTR.
absl::Status WriteAll(int fd, std::string_view bytes,
                      const std::filesystem::path& path) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return ErrnoError("write", path);
    }
    done += static_cast<size_t>(n);
  }
  return absl::OkStatus();
}

absl::Status FsyncPath(const std::filesystem::path& path, int flags) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return ErrnoError("open", path);
  const int rc = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  errno = saved;
  if (rc != 0) return ErrnoError("fsync", path);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<FileBlobStore>> FileBlobStore::Open(
    const std::filesystem::path& root) {
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(root / "tmp"));
  // Files in tmp/ are writes that never reached their final name.
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator(root / "tmp", ec)) {
    std::filesystem::remove(entry.path(), ec);
  }
  if (ec) {
    return absl::InternalError(absl::StrCat(
        "cannot clean ", (root / "tmp").string(), ": ", ec.message()));
  }
  return std::unique_ptr<FileBlobStore>(new FileBlobStore(root));
}

std::filesystem::path FileBlobStore::PathFor(const std::string& digest) const {
  return root_ / digest.substr(0, 2) / digest.substr(2);
}

bool FileBlobStore::Contains(const std::string& digest) const {
  std::error_code ec;
  return IsSha256Hex(digest) && std::filesystem::exists(PathFor(digest), ec);
}

absl::StatusOr<std::string> FileBlobStore::Put(std::string_view bytes) {
  const std::string digest = Sha256Hex(bytes);
  const std::filesystem::path final_path = PathFor(digest);
  std::error_code ec;
  if (std::filesystem::exists(final_path, ec)) return digest;

  const std::filesystem::path shard = final_path.parent_path();
  std::filesystem::create_directories(shard, ec);
  if (ec) return IoError("cannot create", shard, ec.value());
  static std::atomic<uint64_t> counter{0};
  const std::filesystem::path tmp_path =
      root_ / "tmp" / absl::StrCat(digest, ".", ::getpid(), ".", counter++);
  const int fd =
      ::open(tmp_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return ErrnoError("create", tmp_path);
  absl::Status status = WriteAll(fd, bytes, tmp_path);
  if (status.ok() && ::fsync(fd) != 0) status = ErrnoError("fsync", tmp_path);
  ::close(fd);
  if (status.ok() && ::rename(tmp_path.c_str(), final_path.c_str()) != 0) {
    status = ErrnoError("rename to", final_path);
  }
  if (!status.ok()) {
    std::filesystem::remove(tmp_path, ec);
    return status;
  }
  TRANSEG_RETURN_IF_ERROR(FsyncPath(shard, O_RDONLY | O_DIRECTORY));
  return digest;
}

absl::StatusOr<std::string> FileBlobStore::Get(
    const std::string& digest) const {
  if (!IsSha256Hex(digest)) {
    return absl::InvalidArgumentError(
        absl::StrCat("'", digest, "' is not a sha256 digest"));
  }
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                           io::ReadFileBytes(PathFor(digest)));
  return VerifiedBlob(digest, std::move(bytes));
}

}  // namespace transeg::store
