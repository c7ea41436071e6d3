// File: core/io/file.h
//
// Whole-file reads and writes and folder creation, with errors that name the
// path. Used by every layer that touches files (weights, PEM files, frames,
// exports); the durable, fsynced writes of the store are in
// core/store/blob_store.h, not here.
#ifndef TRANSEG_CORE_IO_FILE_H_
#define TRANSEG_CORE_IO_FILE_H_

#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace transeg::io {

// Reads a whole file into memory.
// Errors: NOT_FOUND when the file does not exist, INTERNAL on read failure.
absl::StatusOr<std::string> ReadFileBytes(const std::filesystem::path& path);

// Writes `bytes` to `path`, replacing the file (its folder must exist).
// Errors: INTERNAL naming the file when it cannot be written completely.
absl::Status WriteFileBytes(const std::filesystem::path& path,
                            std::string_view bytes);

// Creates the folder `dir` and its missing parents; OK when it exists.
// Errors: INTERNAL "cannot create <dir>: <reason>".
absl::Status CreateDirectories(const std::filesystem::path& dir);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_FILE_H_
