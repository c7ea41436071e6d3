#include "client/io/annotation_formats.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <tuple>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;

// The ontology's class drawn black (CVAT's background), or nullptr.
const data::ClassInfo* BlackClass(const data::Ontology& ontology) {
  return ontology.FindColour({0, 0, 0});
}

bool AllDigits(absl::string_view text) {
  return !text.empty() &&
         std::all_of(text.begin(), text.end(),
                     [](unsigned char c) { return std::isdigit(c) != 0; });
}

// "R,G,B" with each part an integer 0..255.
bool ParseColour(absl::string_view text, data::Rgb* colour) {
  const std::vector<absl::string_view> parts = absl::StrSplit(text, ',');
  if (parts.size() != 3) return false;
  for (int k = 0; k < 3; ++k) {
    const absl::string_view part = absl::StripAsciiWhitespace(parts[k]);
    int value = -1;
    if (!AllDigits(part) || !absl::SimpleAtoi(part, &value) || value > 255)
      return false;
    (*colour)[k] = static_cast<std::uint8_t>(value);
  }
  return true;
}

// Stem -> frame of the picks listed in the task's manifest.json (none
// without one).
absl::StatusOr<std::map<std::string, FrameRef>> ManifestStems(
    const FileTree& task) {
  std::map<std::string, FrameRef> stems;
  const std::string path = "manifest.json";
  if (!task.Contains(path)) return stems;
  TRANSEG_ASSIGN_OR_RETURN(std::string text, task.Read(path));
  const nlohmann::json manifest = nlohmann::json::parse(text, nullptr, false);
  if (manifest.is_discarded() || !manifest.contains("picks") ||
      !manifest["picks"].is_array()) {
    return absl::InvalidArgumentError(
        absl::StrCat(task.Name(path), " is not a `transeg picks` manifest"));
  }
  for (const nlohmann::json& pick : manifest["picks"]) {
    if (!pick.contains("stem")) continue;  // An ids-format pick.
    if (!pick["stem"].is_string() || !pick.contains("sequence") ||
        !pick["sequence"].is_string() || !pick.contains("index") ||
        !pick["index"].is_number_integer()) {
      return absl::InvalidArgumentError(absl::StrCat(
          task.Name(path), ": a pick with a stem but no sequence or index"));
    }
    stems[pick["stem"].get<std::string>()] = {
        pick["sequence"].get<std::string>(), pick["index"].get<int64_t>()};
  }
  return stems;
}

}  // namespace

absl::StatusOr<MaskFormat> ParseMaskFormat(const std::string& text) {
  if (text.empty() || text == "ids") return MaskFormat::kIds;
  if (text == "cvat-mask") return MaskFormat::kCvatMask;
  if (text == "colour") return MaskFormat::kColour;
  return absl::InvalidArgumentError(absl::StrCat(
      "--format must be ids, cvat-mask or colour, got '", text, "'"));
}

absl::StatusOr<std::string> FormatCvatLabelmap(const data::Ontology& ontology) {
  std::string text = "# label:color_rgb:parts:actions\n";
  const data::ClassInfo* black = BlackClass(ontology);
  if (black != nullptr) absl::StrAppend(&text, kCvatBackground, ":0,0,0::\n");
  for (const data::ClassInfo& c : ontology.classes()) {
    if (&c == black) continue;
    if (c.name.find_first_of(":\r\n") != std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("class '", c.name, "' of ontology '", ontology.name(),
                       "' holds ':' or a line break, which labelmap.txt "
                       "cannot spell"));
    }
    absl::StrAppendFormat(&text, "%s:%d,%d,%d::\n", c.name, c.colour[0],
                          c.colour[1], c.colour[2]);
  }
  return text;
}

absl::StatusOr<std::vector<LabelmapEntry>> ParseCvatLabelmap(
    const std::string& text) {
  std::vector<LabelmapEntry> entries;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);  // Also a Windows '\r'.
    if (line.empty() || line.front() == '#') continue;
    const std::vector<absl::string_view> fields = absl::StrSplit(line, ':');
    LabelmapEntry entry;
    entry.name = std::string(absl::StripAsciiWhitespace(fields[0]));
    if (entry.name.empty() || fields.size() < 2 ||
        !ParseColour(fields[1], &entry.colour)) {
      return absl::InvalidArgumentError(
          absl::StrCat("labelmap line ", line_number, " '", std::string(line),
                       "' is not name:R,G,B:parts:actions"));
    }
    for (const LabelmapEntry& e : entries) {
      if (e.name == entry.name) {
        return absl::InvalidArgumentError(absl::StrCat(
            "labelmap line ", line_number, " repeats '", entry.name, "'"));
      }
    }
    entries.push_back(std::move(entry));
  }
  return entries;
}

absl::StatusOr<data::Ontology> BindLabelmap(
    const std::vector<LabelmapEntry>& labelmap, const data::Ontology& ontology,
    const std::string& source) {
  const data::ClassInfo* black = BlackClass(ontology);
  std::vector<data::ClassInfo> classes;
  std::vector<int> ignore;
  for (const LabelmapEntry& entry : labelmap) {
    const data::ClassInfo* match = nullptr;
    for (const data::ClassInfo& c : ontology.classes()) {
      if (c.name == entry.name) match = &c;
    }
    if (match == nullptr && entry.name == kCvatBackground) {
      if (black == nullptr) continue;  // Its pixels fail as unknown colours.
      match = black;
    }
    if (match == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": label '", entry.name,
                       "' is no class of ontology '", ontology.name(), "'"));
    }
    classes.push_back({match->id, match->name, entry.colour});
    if (ontology.IsIgnored(match->id)) ignore.push_back(match->id);
  }
  if (classes.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": the labelmap names no class"));
  }
  // Create refuses a colour or an id used twice, with the message we want.
  absl::StatusOr<data::Ontology> bound =
      data::Ontology::Create(source, std::move(classes), std::move(ignore));
  if (!bound.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, ": ", std::string(bound.status().message())));
  }
  return bound;
}

std::string CvatStem(const FrameRef& frame) {
  return absl::StrFormat("%s_%06d", frame.sequence, frame.index);
}

absl::StatusOr<FrameRef> ParseCvatStem(const std::string& stem) {
  const size_t at = stem.rfind('_');
  FrameRef frame;
  if (at == std::string::npos || at == 0 ||
      !AllDigits(absl::string_view(stem).substr(at + 1)) ||
      !absl::SimpleAtoi(absl::string_view(stem).substr(at + 1), &frame.index)) {
    return absl::InvalidArgumentError(
        absl::StrCat("image stem '", stem,
                     "' is not <sequence>_<frame index> (e.g. creek_000001)"));
  }
  frame.sequence = stem.substr(0, at);
  return frame;
}

std::string FormatCvatImageSet(const std::vector<std::string>& stems) {
  std::string text;
  for (const std::string& s : stems) absl::StrAppend(&text, s, "\n");
  return text;
}

std::string FormatColourLegend(const data::Ontology& ontology) {
  std::string text;
  for (const data::ClassInfo& c : ontology.classes()) {
    absl::StrAppendFormat(&text, "%d %s %d %d %d\n", c.id, c.name, c.colour[0],
                          c.colour[1], c.colour[2]);
  }
  return text;
}

absl::StatusOr<cv::Mat> DecodeColourMask(const std::string& png,
                                         const data::Ontology& colours,
                                         const std::string& name) {
  if (png.rfind("\x89PNG", 0) != 0) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": not a PNG"));
  }
  cv::Mat decoded;
  try {
    // UNCHANGED keeps grey and alpha visible (to refuse them); a palette
    // PNG comes back as its colours.
    decoded = cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8UC1,
                                   const_cast<char*>(png.data())),
                           cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": cannot decode: ", e.what()));
  }
  if (decoded.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": corrupt or undecodable PNG"));
  }
  if (decoded.type() != CV_8UC3) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ": a colour mask must be an 8-bit RGB PNG, this one has ",
        decoded.channels(), " channel(s) of ", decoded.elemSize1() * 8,
        " bits"));
  }
  cv::Mat rgb;
  cv::cvtColor(decoded, rgb, cv::COLOR_BGR2RGB);
  absl::StatusOr<cv::Mat> ids = colours.ColoursToIds(rgb);
  if (!ids.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": ", std::string(ids.status().message())));
  }
  return ids;
}

absl::StatusOr<std::string> EncodeIdPng(const cv::Mat& ids) {
  if (ids.empty() || ids.type() != CV_8UC1) {
    return absl::InvalidArgumentError("id map must be non-empty CV_8UC1");
  }
  std::vector<uchar> encoded;
  if (!cv::imencode(".png", ids, encoded)) {
    return absl::InternalError("PNG encoding of an id map failed");
  }
  return std::string(encoded.begin(), encoded.end());
}

absl::StatusOr<std::vector<CvatMask>> ListCvatMasks(const FileTree& task) {
  const std::string class_dir = "SegmentationClass/";
  TRANSEG_ASSIGN_OR_RETURN(auto manifest_stems, ManifestStems(task));
  std::vector<CvatMask> masks;
  bool has_class_dir = false;
  for (const std::string& file : task.files()) {
    if (file.rfind(class_dir, 0) != 0) continue;
    has_class_dir = true;
    // CVAT names a mask after its image's path in the task, which keeps
    // the folders of the archive the task was made from
    // (SegmentationClass/JPEGImages/<stem>.png): only the stem counts.
    const fs::path name = fs::path(file).filename();
    if (!HasExtension(name, ".png")) continue;
    const std::string stem = name.stem().string();
    const auto listed = manifest_stems.find(stem);
    if (listed != manifest_stems.end()) {
      masks.push_back({listed->second, file});
      continue;
    }
    absl::StatusOr<FrameRef> frame = ParseCvatStem(stem);
    if (!frame.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          task.Name(file), ": ", std::string(frame.status().message())));
    }
    masks.push_back({*std::move(frame), file});
  }
  if (!has_class_dir) {
    return absl::NotFoundError(
        absl::StrCat(task.Name(class_dir),
                     " is missing: not a CVAT segmentation mask export"));
  }
  std::sort(masks.begin(), masks.end(),
            [](const CvatMask& a, const CvatMask& b) {
              return std::tie(a.frame.sequence, a.frame.index, a.file) <
                     std::tie(b.frame.sequence, b.frame.index, b.file);
            });
  for (size_t k = 1; k < masks.size(); ++k) {
    if (masks[k].frame == masks[k - 1].frame) {
      return absl::InvalidArgumentError(
          absl::StrCat(task.Name(masks[k - 1].file), " and ",
                       task.Name(masks[k].file), " both name frame ",
                       masks[k].frame.sequence, "/", masks[k].frame.index));
    }
  }
  return masks;
}

}  // namespace transeg::client
