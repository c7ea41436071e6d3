#include "core/eval/pictures.h"

#include <algorithm>
#include <array>
#include <fstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::eval {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.45;
constexpr int kLine = 18;  // text line height, px
const cv::Scalar kInk(30, 30, 30);
const cv::Scalar kPaper(255, 255, 255);

cv::Scalar Bgr(const data::Rgb& c) { return cv::Scalar(c[2], c[1], c[0]); }

absl::StatusOr<cv::Mat> IdsAtSize(const cv::Mat& ids, cv::Size size) {
  if (ids.empty() || ids.type() != CV_8UC1) {
    return absl::InvalidArgumentError("label map must be non-empty CV_8UC1");
  }
  if (ids.size() == size) return ids;
  cv::Mat resized;
  cv::resize(ids, resized, size, 0, 0, cv::INTER_NEAREST);
  return resized;
}

// Bars of the present classes, in id order.
struct Bar {
  std::string name;
  double iou;
  data::Rgb colour;
};
std::vector<Bar> BarsOf(const MiouReport& report) {
  std::vector<Bar> bars;
  for (const ClassScore& c : report.scores.classes) {
    if (!c.present) continue;
    const data::ClassInfo* info = report.ontology.Find(c.id);
    bars.push_back({info != nullptr ? info->name : absl::StrCat("id_", c.id),
                    c.iou,
                    info != nullptr ? info->colour : data::Rgb{128, 128, 128}});
  }
  return bars;
}

std::string ChartTitle(const MiouReport& report) {
  return absl::StrFormat("per-class IoU (%s), mIoU %.2f over %d classes",
                         report.ontology.name(), 100 * report.scores.mean_iou,
                         report.scores.present_ids.size());
}

// Chart geometry shared by the PNG and SVG renderings.
constexpr int kChartLabelWidth = 190;
constexpr int kChartBarWidth = 400;
constexpr int kChartRow = 22;
constexpr int kChartTop = 34;

}  // namespace

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

absl::StatusOr<cv::Mat> ColourOverlay(const cv::Mat& frame, const cv::Mat& ids,
                                      const data::Ontology& ontology,
                                      double alpha) {
  if (frame.empty() || frame.type() != CV_8UC3) {
    return absl::InvalidArgumentError("frame must be non-empty CV_8UC3 (BGR)");
  }
  if (!(alpha >= 0 && alpha <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("alpha ", alpha, " outside 0..1"));
  }
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat labels, IdsAtSize(ids, frame.size()));
  std::array<cv::Vec3b, 256> colour{};
  std::array<bool, 256> known{}, blend{};
  for (const data::ClassInfo& c : ontology.classes()) {
    colour[c.id] = cv::Vec3b(c.colour[2], c.colour[1], c.colour[0]);
    known[c.id] = true;
    blend[c.id] = !ontology.IsIgnored(c.id);
  }
  cv::Mat out(frame.size(), CV_8UC3);
  for (int y = 0; y < frame.rows; ++y) {
    const cv::Vec3b* in = frame.ptr<cv::Vec3b>(y);
    const std::uint8_t* id = labels.ptr<std::uint8_t>(y);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < frame.cols; ++x) {
      if (!known[id[x]]) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "id %d at pixel (%d,%d) is no class of ontology '%s'", id[x], x, y,
            ontology.name()));
      }
      if (!blend[id[x]]) {
        o[x] = in[x];
        continue;
      }
      for (int k = 0; k < 3; ++k) {
        o[x][k] = cv::saturate_cast<std::uint8_t>((1 - alpha) * in[x][k] +
                                                  alpha * colour[id[x]][k]);
      }
    }
  }
  return out;
}

absl::StatusOr<cv::Mat> SideBySide(const cv::Mat& frame, const cv::Mat& gt,
                                   const cv::Mat& pred,
                                   const data::Ontology& ontology) {
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat gt_overlay,
                           ColourOverlay(frame, gt, ontology, 0.6));
  TRANSEG_ASSIGN_OR_RETURN(cv::Mat pred_overlay,
                           ColourOverlay(frame, pred, ontology, 0.6));
  // Legend entries: every class present in either map, in id order.
  std::array<bool, 256> present{};
  for (const cv::Mat* m : {&gt, &pred}) {
    for (int y = 0; y < m->rows; ++y) {
      const std::uint8_t* row = m->ptr<std::uint8_t>(y);
      for (int x = 0; x < m->cols; ++x) present[row[x]] = true;
    }
  }
  std::vector<const data::ClassInfo*> legend;
  for (const data::ClassInfo& c : ontology.classes()) {
    if (present[c.id]) legend.push_back(&c);
  }
  const int gap = 6, w = frame.cols, h = frame.rows;
  const int width = 3 * w + 4 * gap;
  const int entry_width = 170;
  const int per_row = std::max(1, (width - 2 * gap) / entry_width);
  const int legend_rows =
      (static_cast<int>(legend.size()) + per_row - 1) / per_row;
  const int title = kLine + 4;
  cv::Mat canvas(title + h + gap + legend_rows * kLine + 2 * gap, width,
                 CV_8UC3, kPaper);
  const char* titles[] = {"frame", "ground truth", "prediction"};
  const cv::Mat* panels[] = {&frame, &gt_overlay, &pred_overlay};
  for (int i = 0; i < 3; ++i) {
    const int x = gap + i * (w + gap);
    panels[i]->copyTo(canvas(cv::Rect(x, title, w, h)));
    cv::putText(canvas, titles[i], {x, kLine - 2}, kFont, kFontScale, kInk, 1,
                cv::LINE_AA);
  }
  for (size_t i = 0; i < legend.size(); ++i) {
    const int x = gap + static_cast<int>(i % per_row) * entry_width;
    const int y = title + h + gap + static_cast<int>(i / per_row) * kLine;
    cv::rectangle(canvas, cv::Rect(x, y + 2, 14, 14), Bgr(legend[i]->colour),
                  cv::FILLED);
    cv::rectangle(canvas, cv::Rect(x, y + 2, 14, 14), kInk, 1);
    cv::putText(canvas, absl::StrCat(legend[i]->id, " ", legend[i]->name),
                {x + 20, y + 14}, kFont, kFontScale, kInk, 1, cv::LINE_AA);
  }
  return canvas;
}

cv::Mat IouBarChart(const MiouReport& report) {
  const std::vector<Bar> bars = BarsOf(report);
  const int width = kChartLabelWidth + kChartBarWidth + 70;
  const int height = kChartTop + static_cast<int>(bars.size()) * kChartRow + 10;
  cv::Mat chart(height, width, CV_8UC3, kPaper);
  cv::putText(chart, ChartTitle(report), {10, 20}, kFont, kFontScale, kInk, 1,
              cv::LINE_AA);
  for (size_t i = 0; i < bars.size(); ++i) {
    const int y = kChartTop + static_cast<int>(i) * kChartRow;
    const int length =
        static_cast<int>(std::lround(bars[i].iou * kChartBarWidth));
    cv::putText(chart, bars[i].name, {10, y + 15}, kFont, kFontScale, kInk, 1,
                cv::LINE_AA);
    // The outline first, so the bar keeps its exact colour and length.
    cv::rectangle(
        chart, cv::Rect(kChartLabelWidth, y + 2, kChartBarWidth, kChartRow - 6),
        cv::Scalar(190, 190, 190), 1);
    if (length > 0) {
      cv::rectangle(chart,
                    cv::Rect(kChartLabelWidth, y + 2, length, kChartRow - 6),
                    Bgr(bars[i].colour), cv::FILLED);
    }
    cv::putText(chart, absl::StrFormat("%.1f", 100 * bars[i].iou),
                {kChartLabelWidth + kChartBarWidth + 8, y + 15}, kFont,
                kFontScale, kInk, 1, cv::LINE_AA);
  }
  return chart;
}

std::string IouBarChartSvg(const MiouReport& report) {
  const std::vector<Bar> bars = BarsOf(report);
  const int width = kChartLabelWidth + kChartBarWidth + 70;
  const int height = kChartTop + static_cast<int>(bars.size()) * kChartRow + 10;
  std::string svg = absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
      "<text x=\"10\" y=\"20\">%s</text>\n",
      width, height, XmlEscape(ChartTitle(report)));
  for (size_t i = 0; i < bars.size(); ++i) {
    const int y = kChartTop + static_cast<int>(i) * kChartRow;
    const data::Rgb& c = bars[i].colour;
    svg += absl::StrFormat(
        "<text x=\"10\" y=\"%d\">%s</text>\n"
        "<rect x=\"%d\" y=\"%d\" width=\"%.1f\" height=\"%d\" "
        "fill=\"rgb(%d,%d,%d)\"/>\n"
        "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" "
        "stroke=\"#bebebe\"/>\n"
        "<text x=\"%d\" y=\"%d\">%.1f</text>\n",
        y + 15, XmlEscape(bars[i].name), kChartLabelWidth, y + 2,
        bars[i].iou * kChartBarWidth, kChartRow - 6, c[0], c[1], c[2],
        kChartLabelWidth, y + 2, kChartBarWidth, kChartRow - 6,
        kChartLabelWidth + kChartBarWidth + 8, y + 15, 100 * bars[i].iou);
  }
  svg += "</svg>\n";
  return svg;
}

absl::Status WriteIouBarChart(const MiouReport& report,
                              const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".png") return WritePng(path, IouBarChart(report));
  if (ext != ".svg") {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": chart must be .png or .svg"));
  }
  std::ofstream out(path, std::ios::binary);
  out << IouBarChartSvg(report);
  out.close();
  if (!out)
    return absl::InternalError(absl::StrCat(path.string(), ": write failed"));
  return absl::OkStatus();
}

}  // namespace transeg::eval
