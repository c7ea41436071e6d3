// File: core/util/temp_dir.h
//
// A private (mode 0700) temporary directory, removed with its contents when
// the owning object is destroyed.
#ifndef TRANSEG_CORE_UTIL_TEMP_DIR_H_
#define TRANSEG_CORE_UTIL_TEMP_DIR_H_

#include <filesystem>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace transeg {

class TempDir {
 public:
  // Creates <system temp dir>/<prefix>XXXXXX.
  // Errors: INTERNAL when it cannot be created.
  static absl::StatusOr<std::unique_ptr<TempDir>> Create(
      const std::string& prefix);
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }

 private:
  explicit TempDir(std::filesystem::path path) : path_(std::move(path)) {}
  const std::filesystem::path path_;
};

}  // namespace transeg

#endif  // TRANSEG_CORE_UTIL_TEMP_DIR_H_
