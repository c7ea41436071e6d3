// File: core/vit/attention_maps.cc
#include "core/vit/attention_maps.h"

#include <algorithm>
#include <numeric>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/io/npy.h"
#include "core/util/status_macros.h"
#include "opencv2/imgproc.hpp"

namespace transeg::vit {

namespace {

// `map` [grid_h * grid_w] as an image of `frame` size whose network input
// was `input` (the frame, or its resize): frame pixel (y, x) is input pixel
// (y * input.h / frame.h, x * input.w / frame.w), which holds patch
// (min(y' / p, grid_h - 1), min(x' / p, grid_w - 1)).
cv::Mat UpsampleNearest(const std::vector<float>& map, int grid_h, int grid_w,
                        int p, cv::Size input, cv::Size frame) {
  cv::Mat out(frame, CV_32FC1);
  for (int y = 0; y < frame.height; ++y) {
    const int gy =
        std::min(static_cast<int>(int64_t{y} * input.height / frame.height) / p,
                 grid_h - 1);
    float* row = out.ptr<float>(y);
    for (int x = 0; x < frame.width; ++x) {
      const int gx =
          std::min(static_cast<int>(int64_t{x} * input.width / frame.width) / p,
                   grid_w - 1);
      row[x] = map[static_cast<size_t>(gy) * grid_w + gx];
    }
  }
  return out;
}

// The map's min..max onto viridis, blended half and half over `bgr`, with a
// colour bar along the right edge (top: max, bottom: min, both printed).
cv::Mat Heatmap(const cv::Mat& values, const cv::Mat& bgr) {
  double lo = 0, hi = 0;
  cv::minMaxLoc(values, &lo, &hi);
  cv::Mat levels;
  values.convertTo(levels, CV_8UC1, hi > lo ? 255.0 / (hi - lo) : 0.0,
                   hi > lo ? -255.0 * lo / (hi - lo) : 0.0);
  cv::Mat colours;
  cv::applyColorMap(levels, colours, cv::COLORMAP_VIRIDIS);
  cv::Mat out;
  cv::addWeighted(bgr, 0.5, colours, 0.5, 0.0, out);
  // Colour bar: one level per row, 255 at the top.
  const int bar_w = std::max(4, out.cols / 40);
  cv::Mat ramp(out.rows, bar_w, CV_8UC1);
  for (int y = 0; y < out.rows; ++y) {
    ramp.row(y).setTo(255 - (out.rows > 1 ? 255 * y / (out.rows - 1) : 0));
  }
  cv::Mat bar;
  cv::applyColorMap(ramp, bar, cv::COLORMAP_VIRIDIS);
  bar.copyTo(out.colRange(out.cols - bar_w, out.cols));
  const double scale = std::max(0.3, out.rows / 600.0);
  const int thickness = std::max(1, out.rows / 300);
  // White-outlined black text left of the bar: the max at the top, the min
  // at the bottom.
  auto label = [&](double v, bool top) {
    const std::string text = absl::StrFormat("%.3g", v);
    int baseline = 0;
    const cv::Size sz = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale,
                                        thickness, &baseline);
    const cv::Point at(std::max(0, out.cols - bar_w - sz.width - 2),
                       top ? sz.height + 1 : out.rows - 2);
    cv::putText(out, text, at, cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar(255, 255, 255), thickness + 1, cv::LINE_AA);
    cv::putText(out, text, at, cv::FONT_HERSHEY_SIMPLEX, scale,
                cv::Scalar(0, 0, 0), thickness, cv::LINE_AA);
  };
  label(hi, true);
  label(lo, false);
  return out;
}

}  // namespace

absl::StatusOr<ClsAttention> ClsAttentionOf(const VitOutput& out,
                                            int num_register_tokens) {
  if (!out.attention) {
    return absl::InvalidArgumentError("the forward pass returned no attention");
  }
  const AttentionMaps& a = *out.attention;
  const int n = out.grid_h * out.grid_w;
  const int first = 1 + num_register_tokens;
  if (a.num_tokens != first + n || a.num_heads < 1 ||
      a.values.size() !=
          static_cast<size_t>(a.num_heads) * a.num_tokens * a.num_tokens) {
    return absl::InvalidArgumentError(
        absl::StrCat("attention over ", a.num_tokens, " tokens of ",
                     a.num_heads, " heads does not fit 1 + ",
                     num_register_tokens, " registers + ", n, " patches"));
  }
  ClsAttention cls;
  cls.grid_h = out.grid_h;
  cls.grid_w = out.grid_w;
  cls.maps.assign(a.num_heads + 1, std::vector<float>(n, 0.0f));
  std::vector<float>& mean = cls.maps.back();
  for (int head = 0; head < a.num_heads; ++head) {
    // Row 0 (the CLS query) of this head.
    const float* row = a.values.data() +
                       static_cast<size_t>(head) * a.num_tokens * a.num_tokens;
    std::copy(row + first, row + first + n, cls.maps[head].begin());
    for (int i = 0; i < n; ++i) mean[i] += row[first + i];
  }
  for (float& v : mean) v /= static_cast<float>(a.num_heads);
  return cls;
}

std::vector<uint8_t> KeepMassMask(const std::vector<float>& values,
                                  double keep) {
  std::vector<size_t> order(values.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return values[a] < values[b]; });
  double total = 0;
  for (float v : values) total += v;
  std::vector<uint8_t> mask(values.size(), 0);
  double cumulative = 0;
  for (size_t i : order) {
    cumulative += total > 0 ? values[i] / total : 0.0;
    mask[i] = cumulative > 1.0 - keep ? 1 : 0;
  }
  return mask;
}

absl::StatusOr<AttentionFigures> RenderAttentionFigures(
    const VitOutput& out, const VitConfig& config, const cv::Mat& bgr_image,
    const AttentionMapsOptions& options) {
  AttentionFigures result;
  TRANSEG_ASSIGN_OR_RETURN(result.cls,
                           ClsAttentionOf(out, config.num_register_tokens));
  const ClsAttention& cls = result.cls;
  // The maps are drawn over the frame at its own size; the network saw it
  // resized when asked.
  const FeaturesOptions& features = options.features;
  const cv::Size input =
      features.resize_height > 0 || features.resize_width > 0
          ? cv::Size(features.resize_width, features.resize_height)
          : bgr_image.size();
  const int p = config.patch_size;
  for (size_t k = 0; k < cls.maps.size(); ++k) {
    AttentionFigure figure;
    const bool mean = k + 1 == cls.maps.size();
    figure.name = mean ? "mean" : absl::StrCat("head", k);
    figure.head = mean ? -1 : static_cast<int>(k);
    const cv::Mat values = UpsampleNearest(cls.maps[k], cls.grid_h, cls.grid_w,
                                           p, input, bgr_image.size());
    TRANSEG_ASSIGN_OR_RETURN(figure.heatmap_png,
                             io::EncodePng(Heatmap(values, bgr_image)));
    std::vector<float> mask_values;
    for (uint8_t m : KeepMassMask(cls.maps[k], options.keep_mass)) {
      mask_values.push_back(m != 0 ? 255.0f : 0.0f);
    }
    cv::Mat mask;
    UpsampleNearest(mask_values, cls.grid_h, cls.grid_w, p, input,
                    bgr_image.size())
        .convertTo(mask, CV_8UC1);
    TRANSEG_ASSIGN_OR_RETURN(figure.mask_png, io::EncodePng(mask));
    result.figures.push_back(std::move(figure));
  }
  return result;
}

absl::Status WriteAttentionMaps(const VitModel& model, const cv::Mat& bgr_image,
                                const AttentionMapsOptions& options,
                                const std::filesystem::path& out_dir) {
  FeaturesOptions features = options.features;
  features.attention = true;
  TRANSEG_ASSIGN_OR_RETURN(
      VitOutput out,
      model.Forward(bgr_image, FeaturesForwardOptions(features)));
  TRANSEG_ASSIGN_OR_RETURN(
      const AttentionFigures rendered,
      RenderAttentionFigures(out, model.config(), bgr_image, options));
  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(out_dir));
  const ClsAttention& cls = rendered.cls;
  const int n = cls.grid_h * cls.grid_w;
  std::vector<float> all;
  all.reserve(cls.maps.size() * n);
  for (const std::vector<float>& m : cls.maps) {
    all.insert(all.end(), m.begin(), m.end());
  }
  TRANSEG_RETURN_IF_ERROR(io::WriteNpy(
      out_dir / "cls_attention.npy",
      {static_cast<int64_t>(cls.maps.size()), cls.grid_h, cls.grid_w},
      all.data()));
  for (const AttentionFigure& figure : rendered.figures) {
    TRANSEG_RETURN_IF_ERROR(io::WriteFileBytes(out_dir / (figure.name + ".png"),
                                               figure.heatmap_png));
    TRANSEG_RETURN_IF_ERROR(io::WriteFileBytes(
        out_dir / (figure.name + "_mask.png"), figure.mask_png));
  }
  return absl::OkStatus();
}

}  // namespace transeg::vit
