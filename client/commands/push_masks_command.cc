// `transeg push-masks DIR --sequence S --ontology O`: uploads annotators'
// label PNGs through SubmitMasks. DIR is a folder or a ZIP archive of one
// (client/io/file_tree.h). With --format ids (default, id PNGs) or colour
// (colour-coded RGB PNGs in the ontology's colours), DIR is either
//   - a folder of label PNGs named like frames: the stem is the frame index
//     as a number (000012.png, 12.png); other files are ignored; or
//   - a folder written by `transeg picks` (it holds manifest.json): the
//     masks of sequence S's picks are DIR/S/masks/<frame stem>.png, where
//     the annotation tool saves them; picks without a mask yet are skipped
//     and counted.
// With --format cvat-mask DIR is a CVAT "Segmentation mask 1.1" export (the
// ZIP CVAT writes, or its contents): SegmentationClass/[<folders>/]
// <sequence>_<index>.png in the colours of DIR/labelmap.txt,
// whose names are matched to the ontology's classes (--sequence, optional,
// keeps one sequence of a task holding several).
// Every mask is decoded and checked against the ontology here first, so a
// bad file is named before anything is sent (all are held in memory); the
// server checks again against the stored frame. Colour masks are sent as grey
// id PNGs.
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/io/annotation_formats.h"
#include "client/io/file_tree.h"
#include "client/io/progress_bar.h"
#include "core/data/ontology.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

struct MaskFile {
  std::string sequence;
  int64_t index = 0;
  // Its path in the FileTree.
  std::string file;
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

// Label PNGs at the top of a plain folder (or archive), by index. Errors:
// INVALID_ARGUMENT for two files naming one index.
absl::StatusOr<std::vector<MaskFile>> ListFolder(const FileTree& tree,
                                                 const std::string& sequence) {
  std::vector<MaskFile> files;
  for (const std::string& file : tree.files()) {
    const fs::path path(file);
    if (file.find('/') != std::string::npos || !HasExtension(path, ".png"))
      continue;
    const int64_t index = IndexOfStem(path.stem().string());
    if (index >= 0) files.push_back({sequence, index, file});
  }
  std::sort(files.begin(), files.end(),
            [](const MaskFile& a, const MaskFile& b) {
              return a.index != b.index ? a.index < b.index : a.file < b.file;
            });
  for (size_t k = 1; k < files.size(); ++k) {
    if (files[k].index == files[k - 1].index) {
      return absl::InvalidArgumentError(absl::StrCat(
          tree.Name(files[k - 1].file), " and ", tree.Name(files[k].file),
          " both name frame ", files[k].index));
    }
  }
  return files;
}

// The masks of `sequence`'s picks in a `transeg picks` folder; `missing`
// counts picks without one.
absl::StatusOr<std::vector<MaskFile>> ListFromManifest(
    const FileTree& tree, const std::string& sequence, int* missing) {
  const std::string manifest_path = "manifest.json";
  TRANSEG_ASSIGN_OR_RETURN(std::string text, tree.Read(manifest_path));
  nlohmann::json manifest = nlohmann::json::parse(text, nullptr, false);
  if (manifest.is_discarded() || !manifest.contains("picks") ||
      !manifest["picks"].is_array()) {
    return absl::InvalidArgumentError(absl::StrCat(
        tree.Name(manifest_path), " is not a `transeg picks` manifest"));
  }
  std::vector<MaskFile> files;
  for (const nlohmann::json& pick : manifest["picks"]) {
    if (!pick.contains("sequence") || !pick.contains("index") ||
        !pick.contains("file") || !pick["index"].is_number_integer() ||
        !pick["file"].is_string()) {
      return absl::InvalidArgumentError(
          absl::StrCat(tree.Name(manifest_path),
                       ": a pick without sequence, index or file"));
    }
    if (pick["sequence"] != sequence) continue;
    const std::string mask = absl::StrCat(
        sequence, "/masks/",
        fs::path(pick["file"].get<std::string>()).stem().string(), ".png");
    if (!tree.Contains(mask)) {
      ++*missing;
      continue;
    }
    files.push_back({sequence, pick["index"].get<int64_t>(), mask});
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
  TRANSEG_ASSIGN_OR_RETURN(MaskFormat format,
                           ParseMaskFormat(line.Get("format")));
  // A CVAT task names the sequence of every mask; the flag then filters.
  const std::string sequence = line.Get("sequence");
  if (sequence.empty() && format != MaskFormat::kCvatMask) {
    return absl::InvalidArgumentError("--sequence is required");
  }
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
  TRANSEG_ASSIGN_OR_RETURN(const FileTree tree, FileTree::Open(dir));
  int missing = 0;
  std::vector<MaskFile> files;
  std::string looked_for;
  // cvat-mask: the labelmap's colours bound to the ontology's ids.
  std::optional<data::Ontology> labelmap;
  if (format == MaskFormat::kCvatMask) {
    const std::string labelmap_path = "labelmap.txt";
    TRANSEG_ASSIGN_OR_RETURN(std::string text, tree.Read(labelmap_path));
    absl::StatusOr<std::vector<LabelmapEntry>> entries =
        ParseCvatLabelmap(text);
    if (!entries.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(tree.Name(labelmap_path), ": ",
                       std::string(entries.status().message())));
    }
    TRANSEG_ASSIGN_OR_RETURN(
        labelmap, BindLabelmap(*entries, *ontology, tree.Name(labelmap_path)));
    TRANSEG_ASSIGN_OR_RETURN(std::vector<CvatMask> masks, ListCvatMasks(tree));
    for (CvatMask& m : masks) {
      if (sequence.empty() || m.frame.sequence == sequence)
        files.push_back({m.frame.sequence, m.frame.index, std::move(m.file)});
    }
    looked_for = absl::StrCat(" (looked for SegmentationClass/[...]",
                              sequence.empty() ? "<sequence>" : sequence,
                              "_<index>.png; CVAT writes none for frames "
                              "without a mask)");
  } else if (tree.Contains("manifest.json")) {
    TRANSEG_ASSIGN_OR_RETURN(files, ListFromManifest(tree, sequence, &missing));
    looked_for = absl::StrCat(" (looked for ", sequence,
                              "/masks/<frame>.png of ", missing, " picks)");
  } else {
    TRANSEG_ASSIGN_OR_RETURN(files, ListFolder(tree, sequence));
    looked_for = " (expected PNGs named by frame index)";
  }
  if (files.empty()) {
    return absl::NotFoundError(
        absl::StrCat("no masks to push in ", dir.string(), looked_for));
  }

  // Every file is decoded before the stream opens, so a bad one stops the
  // push with nothing sent.
  std::vector<v1::Mask> masks;
  for (const MaskFile& file : files) {
    TRANSEG_ASSIGN_OR_RETURN(std::string png, tree.Read(file.file));
    absl::StatusOr<cv::Mat> ids;
    if (format == MaskFormat::kIds) {
      ids = data::DecodeLabelMap(png, *ontology);
      if (!ids.ok()) {
        return absl::Status(
            ids.status().code(),
            absl::StrCat(tree.Name(file.file), ": ", ids.status().message()));
      }
    } else {
      ids = DecodeColourMask(
          png, format == MaskFormat::kCvatMask ? *labelmap : *ontology,
          tree.Name(file.file));
      TRANSEG_RETURN_IF_ERROR(ids.status());
      TRANSEG_ASSIGN_OR_RETURN(png, EncodeIdPng(*ids));
    }
    v1::Mask& mask = masks.emplace_back();
    mask.set_sequence_id(file.sequence);
    mask.set_index(file.index);
    mask.set_ontology(ontology_name);
    mask.set_annotator(line.Get("annotator"));
    mask.set_kind(kind);
    mask.mutable_labels()->set_width(ids->cols);
    mask.mutable_labels()->set_height(ids->rows);
    mask.mutable_labels()->set_png(std::move(png));
  }

  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));
  ProgressBar progress(
      absl::StrCat("push-masks ",
                   sequence.empty() ? dir.filename().string() : sequence),
      static_cast<int64_t>(files.size()));
  const bool show_progress = !line.Has("no-progress");
  std::unique_ptr<Client::MaskStream> stream =
      connection.client->StartSubmitMasks();
  size_t sent = 0;
  for (const v1::Mask& mask : masks) {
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
      const std::string frame = absl::StrCat(f.sequence, "/", f.index);
      const size_t at = m.find(frame);
      if (at != std::string::npos &&
          (at + frame.size() == m.size() ||
           !std::isdigit(static_cast<unsigned char>(m[at + frame.size()])))) {
        file = tree.Name(f.file);
      }
    }
    return absl::Status(receipt.status().code(),
                        file.empty() ? m : absl::StrCat(file, ": ", m));
  }
  std::vector<std::string> sequences;
  for (const MaskFile& f : files) {
    if (sequences.empty() || sequences.back() != f.sequence)
      sequences.push_back(f.sequence);
  }
  std::printf(
      "sequence %s: %zu masks sent, %lld stored, %lld unchanged%s\n",
      absl::StrJoin(sequences, ", ").c_str(), sent,
      static_cast<long long>(receipt->masks_stored()),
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
      "[--format ids|cvat-mask|colour] [--kind annotation|ground-truth] "
      "[--annotator NAME]",
      {
          {"sequence", "NAME",
           "the sequence the masks belong to (cvat-mask: optional, keeps only "
           "that sequence's masks)"},
          {"format", "NAME",
           "ids (default: id PNGs), colour (colour-coded PNGs in the "
           "ontology's colours) or cvat-mask (a CVAT Segmentation mask 1.1 "
           "export)"},
          {"ontology", "NAME", "davis, rellis, rellis-train or rugd"},
          {"kind", "KIND", "annotation (default) or ground-truth"},
          {"annotator", "NAME", "who drew the masks (stored for audit)"},
          {"no-progress", "", "do not draw the progress bar"},
      }};
  return RunCommand(spec, args, PushMasks);
}

}  // namespace transeg::client
