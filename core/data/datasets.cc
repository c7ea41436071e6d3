#include "core/data/datasets.h"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::data {
namespace {

namespace fs = std::filesystem;

absl::Status RequireDirectory(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat(dir.string(), ": no such directory"));
  }
  return absl::OkStatus();
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), ::tolower);
  return s;
}

bool HasExtension(const fs::path& p, std::initializer_list<const char*> exts) {
  const std::string ext = Lower(p.extension().string());
  for (const char* e : exts) {
    if (ext == e) return true;
  }
  return false;
}

// Regular files in `dir` with one of `exts`, sorted by name.
std::vector<fs::path> FilesIn(const fs::path& dir,
                              std::initializer_list<const char*> exts) {
  std::vector<fs::path> files;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && HasExtension(e.path(), exts)) {
      files.push_back(e.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

// Sub-folder names of `dir`, sorted.
std::vector<std::string> SubfoldersOf(const fs::path& dir) {
  std::vector<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.is_directory()) names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

absl::StatusOr<std::vector<std::string>> ReadLines(const fs::path& path) {
  std::ifstream in(path);
  if (!in)
    return absl::NotFoundError(absl::StrCat(path.string(), ": no such file"));
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
  }
  return lines;
}

bool IsBlank(const std::string& s) {
  return s.find_first_not_of(" \t") == std::string::npos;
}

}  // namespace

absl::StatusOr<std::vector<Sample>> ListRellis3d(
    const fs::path& root, const std::vector<std::string>& sequences) {
  TRANSEG_RETURN_IF_ERROR(RequireDirectory(root));
  std::vector<std::string> names = sequences;
  if (names.empty()) {
    for (const std::string& name : SubfoldersOf(root)) {
      std::error_code ec;
      if (fs::is_directory(root / name / "pylon_camera_node", ec)) {
        names.push_back(name);
      }
    }
  }
  std::vector<Sample> samples;
  for (const std::string& seq : names) {
    const fs::path images = root / seq / "pylon_camera_node";
    const fs::path labels = root / seq / "pylon_camera_node_label_id";
    TRANSEG_RETURN_IF_ERROR(RequireDirectory(images));
    TRANSEG_RETURN_IF_ERROR(RequireDirectory(labels));
    for (const fs::path& image : FilesIn(images, {".jpg", ".jpeg", ".png"})) {
      const fs::path label = labels / (image.stem().string() + ".png");
      std::error_code ec;
      if (!fs::is_regular_file(label, ec)) continue;
      samples.push_back({seq, image.stem().string(), image, label});
    }
  }
  if (samples.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(root.string(), ": no labelled RELLIS-3D frame found"));
  }
  return samples;
}

absl::StatusOr<std::vector<Sample>> ReadRellis3dSplit(
    const fs::path& root, const fs::path& split_file) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<std::string> lines,
                           ReadLines(split_file));
  std::vector<Sample> samples;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlank(lines[i])) continue;
    std::istringstream fields(lines[i]);
    std::string image, label, extra;
    fields >> image >> label;
    const fs::path image_path(image);
    // "<seq>/pylon_camera_node/<file>": three components, sequence first.
    const bool ok = !label.empty() && !(fields >> extra) &&
                    std::distance(image_path.begin(), image_path.end()) == 3;
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(split_file.string(), ":", i + 1,
                       ": expected '<seq>/pylon_camera_node/<stem>.jpg "
                       "<seq>/pylon_camera_node_label_id/<stem>.png', got '",
                       lines[i], "'"));
    }
    samples.push_back({image_path.begin()->string(), image_path.stem().string(),
                       root / image_path, root / label});
  }
  return samples;
}

absl::StatusOr<std::vector<Sample>> ListRugd(
    const fs::path& root, const std::vector<std::string>& sequences) {
  const fs::path frames = root / "RUGD_frames-with-annotations";
  const fs::path annotations = root / "RUGD_annotations";
  TRANSEG_RETURN_IF_ERROR(RequireDirectory(frames));
  TRANSEG_RETURN_IF_ERROR(RequireDirectory(annotations));
  const std::vector<std::string> names =
      sequences.empty() ? SubfoldersOf(annotations) : sequences;
  std::vector<Sample> samples;
  for (const std::string& seq : names) {
    TRANSEG_RETURN_IF_ERROR(RequireDirectory(annotations / seq));
    for (const fs::path& label : FilesIn(annotations / seq, {".png"})) {
      const fs::path image = frames / seq / label.filename();
      std::error_code ec;
      if (!fs::is_regular_file(image, ec)) {
        return absl::InvalidArgumentError(absl::StrCat(
            label.string(), ": annotation without its frame ", image.string()));
      }
      samples.push_back({seq, label.stem().string(), image, label});
    }
  }
  if (samples.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(root.string(), ": no annotated RUGD frame found"));
  }
  return samples;
}

absl::StatusOr<Ontology> ReadRugdColormap(const fs::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<std::string> lines, ReadLines(path));
  std::vector<ClassInfo> classes;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (IsBlank(lines[i])) continue;
    std::istringstream fields(lines[i]);
    ClassInfo c;
    int r = -1, g = -1, b = -1;
    std::string extra;
    fields >> c.id >> c.name >> r >> g >> b;
    const bool ok = !fields.fail() && !(fields >> extra) && r >= 0 &&
                    r <= 255 && g >= 0 && g <= 255 && b >= 0 && b <= 255;
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ":", i + 1,
                       ": expected 'id name R G B', got '", lines[i], "'"));
    }
    c.colour = {static_cast<std::uint8_t>(r), static_cast<std::uint8_t>(g),
                static_cast<std::uint8_t>(b)};
    classes.push_back(std::move(c));
  }
  return Ontology::Create("rugd", std::move(classes), {0});
}

absl::StatusOr<std::vector<Sample>> ListDavis(
    const fs::path& root, const std::vector<std::string>& sequences,
    const std::string& resolution) {
  std::vector<Sample> samples;
  for (const std::string& seq : sequences) {
    const fs::path images = root / "JPEGImages" / resolution / seq;
    const fs::path labels = root / "Annotations" / resolution / seq;
    TRANSEG_RETURN_IF_ERROR(RequireDirectory(images));
    for (const fs::path& image : FilesIn(images, {".jpg", ".jpeg"})) {
      fs::path label = labels / (image.stem().string() + ".png");
      std::error_code ec;
      if (!fs::is_regular_file(label, ec)) label.clear();
      samples.push_back({seq, image.stem().string(), image, label});
    }
  }
  if (samples.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(root.string(), ": no DAVIS frame found"));
  }
  return samples;
}

absl::StatusOr<std::vector<std::string>> ReadDavisImageSet(
    const fs::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<std::string> lines, ReadLines(path));
  std::vector<std::string> names;
  for (std::string& line : lines) {
    if (!IsBlank(line)) {
      std::istringstream fields(line);
      std::string name;
      fields >> name;
      names.push_back(name);
    }
  }
  if (names.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": no sequence listed"));
  }
  return names;
}

absl::StatusOr<std::vector<std::string>> ListDavisSequences(
    const fs::path& root, const std::string& resolution) {
  const fs::path images = root / "JPEGImages" / resolution;
  TRANSEG_RETURN_IF_ERROR(RequireDirectory(images));
  return SubfoldersOf(images);
}

absl::StatusOr<std::vector<Sample>> ListFrameFolder(
    const fs::path& frames_dir, const fs::path& labels_dir) {
  TRANSEG_RETURN_IF_ERROR(RequireDirectory(frames_dir));
  if (!labels_dir.empty())
    TRANSEG_RETURN_IF_ERROR(RequireDirectory(labels_dir));
  std::vector<Sample> samples;
  const std::string sequence =
      frames_dir.filename().empty()
          ? frames_dir.parent_path().filename().string()
          : frames_dir.filename().string();
  for (const fs::path& image : FilesIn(frames_dir, {".jpg", ".jpeg", ".png"})) {
    fs::path label;
    if (!labels_dir.empty()) {
      label = labels_dir / (image.stem().string() + ".png");
      std::error_code ec;
      if (!fs::is_regular_file(label, ec)) label.clear();
    }
    samples.push_back({sequence, image.stem().string(), image, label});
  }
  if (samples.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(frames_dir.string(), ": no *.jpg/*.png frames"));
  }
  return samples;
}

}  // namespace transeg::data
