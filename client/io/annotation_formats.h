// File: client/io/annotation_formats.h
//
// The folder layouts annotation tools read and write, as plain functions
// (no gRPC here) that `transeg picks` and `transeg push-masks` call:
//   - ids: label PNGs holding class ids (what the store keeps);
//   - colour: RUGD-style colour-coded RGB PNGs, colours = the ontology's;
//   - cvat-mask: a CVAT "Segmentation mask 1.1" task (docs/annotation-
//     formats.md), a folder or a ZIP archive: labelmap.txt,
//     ImageSets/Segmentation/default.txt, JPEGImages/<stem>.<ext>,
//     SegmentationClass/[<folders>/]<stem>.png, with stems
//     "<sequence>_<index, 6 digits>".
// Everything here is stateless and thread-safe.
#ifndef TRANSEG_CLIENT_IO_ANNOTATION_FORMATS_H_
#define TRANSEG_CLIENT_IO_ANNOTATION_FORMATS_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/io/file_tree.h"
#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "opencv2/core.hpp"

namespace transeg::client {

// How label masks are laid out on disk.
enum class MaskFormat { kIds, kCvatMask, kColour };

// "ids" (also the empty string), "cvat-mask" or "colour".
// Errors: INVALID_ARGUMENT for any other text, quoting it.
absl::StatusOr<MaskFormat> ParseMaskFormat(const std::string& text);

// CVAT's name for its black class: its exporter adds a black "background"
// label to a task that has none (CVAT's formats/utils.py make_colormap).
inline constexpr char kCvatBackground[] = "background";

// One line of a CVAT labelmap.txt: "name:R,G,B:parts:actions".
struct LabelmapEntry {
  // Class name as CVAT shows it.
  std::string name;
  // Mask colour, RGB.
  data::Rgb colour = {0, 0, 0};
};

// labelmap.txt for `ontology`: the header "# label:color_rgb:parts:actions",
// then the ontology's black class (if any) named "background", then every
// other class in id order as "name:R,G,B::".
// Errors: INVALID_ARGUMENT when a class name holds ':' or a line break
// (the format cannot spell it).
absl::StatusOr<std::string> FormatCvatLabelmap(const data::Ontology& ontology);

// Parses labelmap.txt text: '#' lines and blank lines are skipped, every
// other line is "name:R,G,B" optionally followed by ":parts:actions".
// Errors: INVALID_ARGUMENT naming the line number for an empty name, a
// colour that is not three integers 0..255, or a repeated name.
absl::StatusOr<std::vector<LabelmapEntry>> ParseCvatLabelmap(
    const std::string& text);

// The colours of a labelmap bound to the ids of `ontology`, matched by
// name; "background" matches the ontology's black class (its own name
// matches too). The result is an ontology named `source` (e.g. the
// labelmap's path, so errors say where colours came from) holding the
// ontology's ids and names with the labelmap's colours; pass it to
// DecodeColourMask. A "background" entry is dropped when the ontology has no
// black class, so its pixels are refused as unknown colours.
// Errors: INVALID_ARGUMENT naming an entry the ontology has no class for,
// or two entries sharing a colour or a class.
absl::StatusOr<data::Ontology> BindLabelmap(
    const std::vector<LabelmapEntry>& labelmap, const data::Ontology& ontology,
    const std::string& source);

// A frame of a stored sequence.
struct FrameRef {
  std::string sequence;
  int64_t index = 0;
  bool operator==(const FrameRef&) const = default;
};

// "<sequence>_<index as 6 digits>" ("creek_000001"; more digits past
// 999999), the image stem of a frame in a CVAT task.
std::string CvatStem(const FrameRef& frame);

// The inverse of CvatStem: splits at the last '_', the rest must be digits.
// Errors: INVALID_ARGUMENT quoting the stem when it has no '_', an empty
// sequence, or a non-numeric or over-long index.
absl::StatusOr<FrameRef> ParseCvatStem(const std::string& stem);

// ImageSets/Segmentation/default.txt: one stem a line.
std::string FormatCvatImageSet(const std::vector<std::string>& stems);

// The RUGD colormap form ("id name R G B" a line, as
// RUGD_annotation-colormap.txt) of `ontology`: the legend beside frames to
// paint in --format colour.
std::string FormatColourLegend(const data::Ontology& ontology);

// Decodes a colour-coded label PNG (8-bit RGB; palette PNGs count as their
// colours) to ids (CV_8UC1) through the colours of `colours` (an ontology,
// or a labelmap bound by BindLabelmap).
// Errors: INVALID_ARGUMENT when the bytes are no PNG, the PNG is grey,
// has alpha or is 16-bit, or a pixel's colour is no class's; every message
// starts with `name` (the file), and an unknown colour's names the colour
// as (R,G,B) and its first pixel (x,y).
absl::StatusOr<cv::Mat> DecodeColourMask(const std::string& png,
                                         const data::Ontology& colours,
                                         const std::string& name);

// Encodes ids (CV_8UC1) as a grey PNG, the form SubmitMasks stores.
// Errors: INVALID_ARGUMENT on a wrong type, INTERNAL when encoding fails.
absl::StatusOr<std::string> EncodeIdPng(const cv::Mat& ids);

// A colour mask of a CVAT task and the frame it labels.
struct CvatMask {
  FrameRef frame;
  // The mask's path in the task (FileTree::Read).
  std::string file;
};

// The masks of a CVAT "Segmentation mask 1.1" export `task` (a folder or the
// ZIP CVAT writes): every PNG under SegmentationClass/, at any depth (CVAT
// writes SegmentationClass/JPEGImages/<stem>.png for a task made from an
// archive holding JPEGImages/), its stem resolved through the task's
// manifest.json (the "stem" of a pick written by `transeg picks --format
// cvat-mask`) when that lists it, else through ParseCvatStem. Frames CVAT
// holds no mask for have no file, so they are not listed. Sorted by
// (sequence, index).
// Errors: NOT_FOUND when nothing lies under SegmentationClass/;
// INVALID_ARGUMENT naming the file for a stem that resolves to no frame,
// two files naming one frame, or a malformed manifest.json.
absl::StatusOr<std::vector<CvatMask>> ListCvatMasks(const FileTree& task);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_IO_ANNOTATION_FORMATS_H_
