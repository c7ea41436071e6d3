// File: client/io/file_tree.h
//
// The files of an annotation task as a folder or as a ZIP archive, the form
// CVAT imports and exports (its "Segmentation mask 1.1" format takes and
// gives only ZIPs). Files are named by relative, '/'-separated paths
// ("SegmentationClass/creek_000001.png") in both forms, so the code reading
// or writing a layout does not care which one it has.
#ifndef TRANSEG_CLIENT_IO_FILE_TREE_H_
#define TRANSEG_CLIENT_IO_FILE_TREE_H_

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/zip_archive.h"
#include "core/io/zip_writer.h"

namespace transeg::client {

// True when the extension of `path` is `extension` (".png", lower case)
// in any case ("A.PNG" has ".png").
bool HasExtension(const std::filesystem::path& path,
                  std::string_view extension);

// Read-only; thread-safe after Open.
class FileTree {
 public:
  // Opens `path`: a directory (every regular file under it, recursively,
  // listed now) or a ZIP archive (its entries; folders skipped).
  // Errors: NOT_FOUND when `path` does not exist; INVALID_ARGUMENT for a
  // file that is no ZIP archive; DATA_LOSS or UNIMPLEMENTED for a damaged or
  // unsupported archive (ZipArchive::Open); INTERNAL when a folder cannot
  // be listed.
  static absl::StatusOr<FileTree> Open(const std::filesystem::path& path);

  // Every file, sorted.
  const std::vector<std::string>& files() const { return files_; }
  bool Contains(const std::string& file) const;

  // The bytes of `file`. Errors: NOT_FOUND when the tree has no such file;
  // INTERNAL for a read failure; an archive's DATA_LOSS or UNIMPLEMENTED
  // (ZipArchive::ReadEntryString). Messages name the file.
  absl::StatusOr<std::string> Read(const std::string& file) const;

  // How messages name `file`: "<folder>/<file>" or "<archive>:<file>".
  std::string Name(const std::string& file) const;

 private:
  FileTree(std::filesystem::path root, std::unique_ptr<io::ZipArchive> zip,
           std::vector<std::string> files)
      : root_(std::move(root)),
        zip_(std::move(zip)),
        files_(std::move(files)) {}

  std::filesystem::path root_;
  // Null for a folder.
  std::shared_ptr<const io::ZipArchive> zip_;
  std::vector<std::string> files_;
};

// Writes a tree: into a ZIP archive when the path ends in ".zip", else into a
// folder (created, with the folders the files need). Not thread-safe.
class FileTreeWriter {
 public:
  // Errors: INTERNAL when the folder or the archive cannot be created.
  static absl::StatusOr<std::unique_ptr<FileTreeWriter>> Create(
      const std::filesystem::path& path);

  // Writes `file` (relative, '/'-separated). A folder's existing file of that
  // name is replaced. Errors: INTERNAL on a write failure; ZipWriter::Add's
  // for an archive.
  absl::Status Write(const std::string& file, std::string_view bytes);

  // Completes an archive (ZipWriter::Finish; until then the path does not
  // exist); a no-op for a folder, whose files are in place as written.
  absl::Status Finish();

 private:
  FileTreeWriter(std::filesystem::path root, std::unique_ptr<io::ZipWriter> zip)
      : root_(std::move(root)), zip_(std::move(zip)) {}

  std::filesystem::path root_;
  // Null for a folder.
  std::unique_ptr<io::ZipWriter> zip_;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_IO_FILE_TREE_H_
