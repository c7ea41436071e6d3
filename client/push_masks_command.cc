// `transeg push-masks DIR --sequence S --ontology O`: uploads annotators'
// label PNGs through SubmitMasks. DIR is either
//   - a folder of label PNGs named like frames: the stem is the frame index
//     as a number (000012.png, 12.png); other files are ignored; or
//   - a folder written by `transeg picks` (it holds manifest.json): the
//     masks of sequence S's picks are DIR/S/masks/<frame stem>.png, where
//     the annotation tool saves them; picks without a mask yet are skipped
//     and counted.
// Every mask is decoded and checked against the ontology here first, so a
// bad file is named before anything is sent; the server checks again
// against the stored frame.
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/command_support.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/progress_bar.h"
#include "core/data/ontology.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

struct MaskFile {
  int64_t index = 0;
  fs::path path;
};

// The frame index a file stem names, or -1.
int64_t IndexOfStem(const std::string& stem) {
  if (stem.empty() ||
      !std::all_of(stem.begin(), stem.end(),
                   [](unsigned char c) { return std::isdigit(c) != 0; })) {
    return -1;
  }
  int64_t index = -1;
  return absl::SimpleAtoi(stem, &index) ? index : -1;
}

// Label PNGs of a plain folder, by index. Errors: INVALID_ARGUMENT for two
// files naming one index, or none at all.
absl::StatusOr<std::vector<MaskFile>> ListFolder(const fs::path& dir) {
  std::vector<MaskFile> files;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return std::tolower(c); });
    if (!e.is_regular_file() || ext != ".png") continue;
    const int64_t index = IndexOfStem(e.path().stem().string());
    if (index >= 0) files.push_back({index, e.path()});
  }
  std::sort(files.begin(), files.end(),
            [](const MaskFile& a, const MaskFile& b) {
              return a.index != b.index ? a.index < b.index : a.path < b.path;
            });
  for (size_t k = 1; k < files.size(); ++k) {
    if (files[k].index == files[k - 1].index) {
      return absl::InvalidArgumentError(absl::StrCat(
          files[k - 1].path.string(), " and ", files[k].path.string(),
          " both name frame ", files[k].index));
    }
  }
  return files;
}

// The masks of `sequence`'s picks in a `transeg picks` folder; `missing`
// counts picks without one.
absl::StatusOr<std::vector<MaskFile>> ListFromManifest(
    const fs::path& dir, const std::string& sequence, int* missing) {
  const fs::path manifest_path = dir / "manifest.json";
  TRANSEG_ASSIGN_OR_RETURN(std::string text, io::ReadFileBytes(manifest_path));
  nlohmann::json manifest = nlohmann::json::parse(text, nullptr, false);
  if (manifest.is_discarded() || !manifest.contains("picks") ||
      !manifest["picks"].is_array()) {
    return absl::InvalidArgumentError(absl::StrCat(
        manifest_path.string(), " is not a `transeg picks` manifest"));
  }
  std::vector<MaskFile> files;
  for (const nlohmann::json& pick : manifest["picks"]) {
    if (!pick.contains("sequence") || !pick.contains("index") ||
        !pick.contains("file") || !pick["index"].is_number_integer() ||
        !pick["file"].is_string()) {
      return absl::InvalidArgumentError(absl::StrCat(
          manifest_path.string(), ": a pick without sequence, index or file"));
    }
    if (pick["sequence"] != sequence) continue;
    const fs::path mask =
        dir / sequence / "masks" /
        (fs::path(pick["file"].get<std::string>()).stem().string() + ".png");
    if (!fs::exists(mask)) {
      ++*missing;
      continue;
    }
    files.push_back({pick["index"].get<int64_t>(), mask});
  }
  std::sort(
      files.begin(), files.end(),
      [](const MaskFile& a, const MaskFile& b) { return a.index < b.index; });
  return files;
}

absl::Status PushMasks(const CommandLine& line) {
  if (line.positional().size() != 1) {
    return absl::InvalidArgumentError("expects exactly one DIR argument");
  }
  const fs::path dir(line.positional().front());
  TRANSEG_ASSIGN_OR_RETURN(std::string sequence, line.Require("sequence"));
  TRANSEG_ASSIGN_OR_RETURN(std::string ontology_name, line.Require("ontology"));
  const data::Ontology* ontology = data::Ontology::FindBuiltin(ontology_name);
  if (ontology == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("--ontology must be davis, rellis, rellis-train or rugd, "
                     "got '",
                     ontology_name, "'"));
  }
  const std::string kind_name = line.Get("kind", "annotation");
  v1::MaskKind kind;
  if (kind_name == "annotation") {
    kind = v1::MASK_KIND_ANNOTATION;
  } else if (kind_name == "ground-truth") {
    kind = v1::MASK_KIND_GROUND_TRUTH;
  } else {
    return absl::InvalidArgumentError(absl::StrCat(
        "--kind must be annotation or ground-truth, got '", kind_name, "'"));
  }
  if (!fs::is_directory(dir)) {
    return absl::NotFoundError(
        absl::StrCat(dir.string(), " is not a directory"));
  }
  int missing = 0;
  const bool from_manifest = fs::exists(dir / "manifest.json");
  TRANSEG_ASSIGN_OR_RETURN(std::vector<MaskFile> files,
                           from_manifest
                               ? ListFromManifest(dir, sequence, &missing)
                               : ListFolder(dir));
  if (files.empty()) {
    return absl::NotFoundError(absl::StrCat(
        "no masks to push in ", dir.string(),
        from_manifest
            ? absl::StrCat(" (looked for ", sequence, "/masks/<frame>.png of ",
                           missing, " picks)")
            : " (expected PNGs named by frame index)"));
  }

  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  ProgressBar progress(absl::StrCat("push-masks ", sequence),
                       static_cast<int64_t>(files.size()));
  const bool show_progress = !line.Has("no-progress");
  std::unique_ptr<Client::MaskStream> stream =
      connection.client->StartSubmitMasks();
  size_t sent = 0;
  for (const MaskFile& file : files) {
    TRANSEG_ASSIGN_OR_RETURN(std::string png, io::ReadFileBytes(file.path));
    absl::StatusOr<cv::Mat> ids = data::DecodeLabelMap(png, *ontology);
    if (!ids.ok()) {
      return absl::Status(
          ids.status().code(),
          absl::StrCat(file.path.string(), ": ", ids.status().message()));
    }
    v1::Mask mask;
    mask.set_sequence_id(sequence);
    mask.set_index(file.index);
    mask.set_ontology(ontology_name);
    mask.set_annotator(line.Get("annotator"));
    mask.set_kind(kind);
    mask.mutable_labels()->set_width(ids->cols);
    mask.mutable_labels()->set_height(ids->rows);
    mask.mutable_labels()->set_png(std::move(png));
    if (!stream->Write(mask)) break;  // Finish says why.
    ++sent;
    if (show_progress)
      progress.Advance(1, static_cast<int64_t>(mask.labels().png().size()));
  }
  if (show_progress) progress.Finish();
  absl::StatusOr<v1::MaskReceipt> receipt = stream->Finish();
  if (!receipt.ok()) {
    // The server names the frame; name the file too.
    const std::string m(receipt.status().message());
    std::string file;
    for (const MaskFile& f : files) {
      const std::string frame = absl::StrCat(sequence, "/", f.index);
      const size_t at = m.find(frame);
      if (at != std::string::npos &&
          (at + frame.size() == m.size() ||
           !std::isdigit(static_cast<unsigned char>(m[at + frame.size()])))) {
        file = f.path.string();
      }
    }
    return absl::Status(receipt.status().code(),
                        file.empty() ? m : absl::StrCat(file, ": ", m));
  }
  std::printf(
      "sequence %s: %zu masks sent, %lld stored, %lld unchanged%s\n",
      sequence.c_str(), sent, static_cast<long long>(receipt->masks_stored()),
      static_cast<long long>(receipt->masks_unchanged()),
      missing > 0
          ? absl::StrCat("; ", missing, " picks have no mask yet").c_str()
          : "");
  return absl::OkStatus();
}

}  // namespace

int RunPushMasks(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "push-masks",
      "DIR --sequence S --ontology davis|rellis|rellis-train|rugd "
      "[--kind annotation|ground-truth] [--annotator NAME]",
      {
          {"sequence", "NAME", "the sequence the masks belong to"},
          {"ontology", "NAME", "davis, rellis, rellis-train or rugd"},
          {"kind", "KIND", "annotation (default) or ground-truth"},
          {"annotator", "NAME", "who drew the masks (stored for audit)"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, PushMasks);
}

}  // namespace transeg::client
