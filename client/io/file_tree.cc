#include "client/io/file_tree.h"

#include <algorithm>
#include <cctype>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"

namespace transeg::client {

namespace fs = std::filesystem;

bool HasExtension(const fs::path& path, std::string_view extension) {
  const std::string ext = path.extension().string();
  return std::equal(
      ext.begin(), ext.end(), extension.begin(), extension.end(),
      [](unsigned char a, unsigned char b) { return std::tolower(a) == b; });
}

absl::StatusOr<FileTree> FileTree::Open(const fs::path& path) {
  std::error_code error;
  const fs::file_status status = fs::status(path, error);
  if (!fs::exists(status)) {
    return absl::NotFoundError(absl::StrCat(path.string(), " does not exist"));
  }
  std::vector<std::string> files;
  if (fs::is_directory(status)) {
    for (auto it = fs::recursive_directory_iterator(path, error);
         !error && it != fs::recursive_directory_iterator();
         it.increment(error)) {
      if (it->is_regular_file()) {
        files.push_back(fs::relative(it->path(), path).generic_string());
      }
    }
    if (error) {
      return absl::InternalError(
          absl::StrCat("cannot list ", path.string(), ": ", error.message()));
    }
    std::sort(files.begin(), files.end());
    return FileTree(path, nullptr, std::move(files));
  }
  absl::StatusOr<std::unique_ptr<io::ZipArchive>> zip =
      io::ZipArchive::Open(path);
  if (absl::IsInvalidArgument(zip.status())) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), " is neither a folder nor a ZIP archive (",
                     zip.status().message(), ")"));
  }
  TRANSEG_RETURN_IF_ERROR(zip.status());
  for (const auto& [name, entry] : (*zip)->entries()) {
    if (!name.empty() && name.back() != '/') files.push_back(name);
  }
  return FileTree(path, *std::move(zip), std::move(files));  // Map: sorted.
}

bool FileTree::Contains(const std::string& file) const {
  return std::binary_search(files_.begin(), files_.end(), file);
}

absl::StatusOr<std::string> FileTree::Read(const std::string& file) const {
  if (!Contains(file)) {
    return absl::NotFoundError(absl::StrCat(Name(file), " does not exist"));
  }
  if (zip_ == nullptr) return io::ReadFileBytes(root_ / file);
  return zip_->ReadEntryString(file);
}

std::string FileTree::Name(const std::string& file) const {
  return zip_ == nullptr ? (root_ / file).string()
                         : absl::StrCat(root_.string(), ":", file);
}

absl::StatusOr<std::unique_ptr<FileTreeWriter>> FileTreeWriter::Create(
    const fs::path& path) {
  std::unique_ptr<io::ZipWriter> zip;
  if (HasExtension(path, ".zip")) {
    if (path.has_parent_path()) {
      TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(path.parent_path()));
    }
    TRANSEG_ASSIGN_OR_RETURN(zip, io::ZipWriter::Create(path));
  } else {
    TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(path));
  }
  return std::unique_ptr<FileTreeWriter>(
      new FileTreeWriter(path, std::move(zip)));
}

absl::Status FileTreeWriter::Write(const std::string& file,
                                   std::string_view bytes) {
  if (zip_ != nullptr) return zip_->Add(file, bytes);
  const fs::path path = root_ / file;
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(path.parent_path()));
  return io::WriteFileBytes(path, bytes);
}

absl::Status FileTreeWriter::Finish() {
  return zip_ == nullptr ? absl::OkStatus() : zip_->Finish();
}

}  // namespace transeg::client
