// File: core/data/label_png.h
//
// Label maps on disk. Datasets store labels as 8-bit PNGs of three kinds:
// grey PNGs holding ids (RELLIS-3D pylon_camera_node_label_id, DAVIS-2016
// {0,255} masks), palette PNGs whose indices are the ids (DAVIS-2017 results,
// this project's own output) and RGB colour-coded PNGs (RUGD). OpenCV's
// imread expands a palette to colours, losing the ids, so the indexed forms
// are read here with libpng directly.
#ifndef TRANSEG_CORE_DATA_LABEL_PNG_H_
#define TRANSEG_CORE_DATA_LABEL_PNG_H_

#include <array>
#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace transeg::data {

// An 8-bit RGB colour (R first, as dataset tables write them).
using Rgb = std::array<std::uint8_t, 3>;

// A decoded id map: CV_8UC1, one id per pixel.
struct IndexedLabels {
  // The ids (palette indices or grey values), CV_8UC1.
  cv::Mat ids;
  // The PNG palette, index -> colour; empty for a grey PNG.
  std::vector<Rgb> palette;
};

// Decodes a grey (1/2/4/8-bit) or palette PNG without any colour
// conversion: the returned ids are the stored sample values.
// Errors: INVALID_ARGUMENT when `bytes` is not a PNG, is corrupt, is 16-bit,
// or holds colour (RGB/RGBA/grey+alpha) samples; the message says which.
absl::StatusOr<IndexedLabels> DecodeIndexedPng(std::string_view bytes);

// Reads `path` and decodes it as above; messages name the file.
// Errors: NOT_FOUND when absent, INVALID_ARGUMENT as DecodeIndexedPng.
absl::StatusOr<IndexedLabels> ReadIndexedPng(const std::filesystem::path& path);

// Writes `ids` (CV_8UC1) as an 8-bit palette PNG with `palette` (at most
// 256 entries; ids beyond its size get black). With an empty palette writes
// a grey PNG. Errors: INVALID_ARGUMENT (wrong type, empty image, palette
// over 256), INTERNAL when the file cannot be written.
absl::Status WriteIndexedPng(const std::filesystem::path& path,
                             const cv::Mat& ids,
                             const std::vector<Rgb>& palette);

// The DAVIS palette (davis2017-evaluation's color map, 256 entries): the
// bit-interleaved PASCAL VOC colour map, 0 black, 1 (128,0,0), 2 (0,128,0)...
const std::vector<Rgb>& DavisPalette();

}  // namespace transeg::data

#endif  // TRANSEG_CORE_DATA_LABEL_PNG_H_
