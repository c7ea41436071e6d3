// File: core/eval/pictures.h
//
// What users look at: class-colour overlays, a frame | ground truth |
// prediction strip with a legend of the classes shown, and a per-class IoU
// bar chart (PNG or SVG). Colours come from the ontology (RGB in the
// ontology, BGR in the returned cv::Mat as OpenCV writes it). All functions
// are pure and thread-safe.
#ifndef TRANSEG_CORE_EVAL_PICTURES_H_
#define TRANSEG_CORE_EVAL_PICTURES_H_

#include <filesystem>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/eval/score.h"
#include "core/io/image.h"
#include "opencv2/core.hpp"

namespace transeg::eval {

// Blends each pixel's class colour over `frame` (CV_8UC3 BGR):
// out = (1 - alpha) * frame + alpha * colour. Ignored (void) ids are left
// unblended. `ids` of another size are resized with nearest neighbour.
// Errors: INVALID_ARGUMENT (wrong types, alpha outside 0..1, an id that is
// no class of the ontology).
absl::StatusOr<cv::Mat> ColourOverlay(const cv::Mat& frame, const cv::Mat& ids,
                                      const data::Ontology& ontology,
                                      double alpha = 0.5);

// frame | ground-truth overlay | prediction overlay, side by side with a
// title over each panel and, below, a legend (colour swatch and name) of
// every class present in the ground truth or the prediction. Label maps of
// another size are resized to the frame with nearest neighbour.
// Errors: as ColourOverlay.
absl::StatusOr<cv::Mat> SideBySide(const cv::Mat& frame, const cv::Mat& gt,
                                   const cv::Mat& pred,
                                   const data::Ontology& ontology);

// Horizontal bars, one per present class in id order, length = IoU, in the
// class colour with the IoU in percent; the mIoU in the title.
cv::Mat IouBarChart(const MiouReport& report);
// The same chart as a standalone SVG document (names XML-escaped).
std::string IouBarChartSvg(const MiouReport& report);

// `s` with & < > " replaced by their entities: safe as XML or HTML text
// and as a double-quoted attribute value.
std::string XmlEscape(const std::string& s);

// Writes a BGR image as PNG (core/io/image.h).
using io::WritePng;

// Writes the bar chart as PNG or SVG by the extension of `path`.
// Errors: INVALID_ARGUMENT (another extension), INTERNAL (write failure).
absl::Status WriteIouBarChart(const MiouReport& report,
                              const std::filesystem::path& path);

}  // namespace transeg::eval

#endif  // TRANSEG_CORE_EVAL_PICTURES_H_
