// File: core/sde/depth_network.cc
#include "core/sde/depth_network.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::sde {
namespace {

absl::Status ConfigError(const std::filesystem::path& path,
                         const std::string& what) {
  return absl::InvalidArgumentError(
      absl::StrCat("depth network config ", path.string(), ": ", what));
}

// The first dimension of a blob is the batch; OpenCV keeps NCHW.
std::vector<int> Shape(const cv::Mat& blob) {
  return std::vector<int>(blob.size.p, blob.size.p + blob.dims);
}

}  // namespace

absl::StatusOr<DepthNetworkConfig> DepthNetworkConfig::FromJsonFile(
    const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(
        absl::StrCat("depth network config not found: ", path.string()));
  }
  std::stringstream text;
  text << in.rdbuf();
  const nlohmann::json j = nlohmann::json::parse(text.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object()) {
    return ConfigError(path, "not a JSON object");
  }
  DepthNetworkConfig c;
  try {
    c.onnx = j.at("onnx").get<std::string>();
    if (c.onnx.is_relative()) c.onnx = path.parent_path() / c.onnx;
    c.input_width = j.value("input_width", c.input_width);
    c.input_height = j.value("input_height", c.input_height);
    c.input_is_rgb = j.value("input_is_rgb", c.input_is_rgb);
    c.scale = j.value("scale", c.scale);
    if (j.contains("mean")) c.mean = j.at("mean").get<std::array<double, 3>>();
    if (j.contains("std")) c.std = j.at("std").get<std::array<double, 3>>();
    c.feature_output = j.value("feature_output", c.feature_output);
    c.disparity_output = j.value("disparity_output", c.disparity_output);
  } catch (const nlohmann::json::exception& e) {
    return ConfigError(path, e.what());
  }
  if (c.input_width < 1 || c.input_height < 1) {
    return ConfigError(path, "input_width and input_height must be >= 1");
  }
  for (double s : c.std) {
    if (!(s > 0)) return ConfigError(path, "every std must be > 0");
  }
  return c;
}

absl::StatusOr<std::unique_ptr<DepthNetwork>> DepthNetwork::Load(
    const std::filesystem::path& config_path) {
  TRANSEG_ASSIGN_OR_RETURN(DepthNetworkConfig config,
                           DepthNetworkConfig::FromJsonFile(config_path));
  return Create(config);
}

absl::StatusOr<std::unique_ptr<DepthNetwork>> DepthNetwork::Create(
    const DepthNetworkConfig& config) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(config.onnx, ec)) {
    return absl::NotFoundError(
        absl::StrCat("depth network ONNX not found: ", config.onnx.string()));
  }
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(config.onnx.string());
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("depth network ", config.onnx.string(),
                     " is not an ONNX model OpenCV DNN can read: ", e.what()));
  }
  if (net.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("depth network ", config.onnx.string(), " has no layers"));
  }
  for (const std::string& name :
       {config.feature_output, config.disparity_output}) {
    if (net.getLayerId(name) < 0) {
      std::vector<std::string> outputs;
      for (const cv::String& s : net.getUnconnectedOutLayersNames()) {
        outputs.push_back(s);
      }
      return absl::InvalidArgumentError(absl::StrCat(
          "depth network ", config.onnx.string(), " has no output named '",
          name, "' (graph outputs: ", absl::StrJoin(outputs, ", "), ")"));
    }
  }
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  std::unique_ptr<DepthNetwork> model(new DepthNetwork(config, std::move(net)));
  // One blank frame: checks the output ranks now rather than on user data.
  const cv::Mat blank(config.input_height, config.input_width, CV_8UC3,
                      cv::Scalar::all(128));
  absl::StatusOr<DepthOutput> probe = model->Run(blank);
  if (!probe.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("depth network ",
                                                   config.onnx.string(), ": ",
                                                   probe.status().message()));
  }
  return model;
}

absl::StatusOr<DepthOutput> DepthNetwork::Run(const cv::Mat& bgr) const {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    return absl::InvalidArgumentError(
        "depth network: expected a non-empty 8-bit 3-channel BGR image");
  }
  std::lock_guard<std::mutex> lock(mutex_);
  try {
    return RunLocked(bgr);
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat("depth network: OpenCV DNN failed: ", e.what()));
  }
}

absl::StatusOr<DepthOutput> DepthNetwork::RunLocked(const cv::Mat& bgr) const {
  const DepthNetworkConfig& c = config_;
  cv::Mat resized;
  cv::resize(bgr, resized, cv::Size(c.input_width, c.input_height), 0, 0,
             cv::INTER_LINEAR);
  cv::Mat image;
  if (c.input_is_rgb) {
    cv::cvtColor(resized, image, cv::COLOR_BGR2RGB);
  } else {
    image = resized;
  }
  image.convertTo(image, CV_32FC3, c.scale);
  // NCHW blob with (x - mean) / std per channel.
  const int sizes[] = {1, 3, c.input_height, c.input_width};
  cv::Mat blob(4, sizes, CV_32F);
  std::vector<cv::Mat> planes;
  cv::split(image, planes);
  const size_t plane = static_cast<size_t>(c.input_height) * c.input_width;
  for (int ch = 0; ch < 3; ++ch) {
    cv::Mat dst(c.input_height, c.input_width, CV_32F,
                blob.ptr<float>() + ch * plane);
    planes[ch].convertTo(dst, CV_32F, 1.0 / c.std[ch], -c.mean[ch] / c.std[ch]);
  }
  net_.setInput(blob);
  std::vector<cv::Mat> outs;
  net_.forward(outs,
               std::vector<cv::String>{c.feature_output, c.disparity_output});
  const std::vector<int> fs = Shape(outs[0]);
  const std::vector<int> ds = Shape(outs[1]);
  if (fs.size() != 4 || fs[0] != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("feature output '", c.feature_output, "' has shape [",
                     absl::StrJoin(fs, ", "), "], expected [1, C, h, w]"));
  }
  if (ds.size() != 4 || ds[0] != 1 || ds[1] != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("disparity output '", c.disparity_output, "' has shape [",
                     absl::StrJoin(ds, ", "), "], expected [1, 1, H, W]"));
  }
  DepthOutput out;
  out.channels = fs[1];
  out.height = fs[2];
  out.width = fs[3];
  const float* f = outs[0].ptr<float>();
  out.features.assign(f, f + static_cast<size_t>(fs[1]) * fs[2] * fs[3]);
  out.disparity = cv::Mat(ds[2], ds[3], CV_32F, outs[1].ptr<float>()).clone();
  return out;
}

absl::StatusOr<std::vector<float>> AdaptiveAveragePool(
    const float* values, int channels, int height, int width,
    int64_t channel_stride, int64_t pixel_stride, int grid_h, int grid_w) {
  if (grid_h < 1 || grid_w < 1 || grid_h > height || grid_w > width) {
    return absl::InvalidArgumentError(
        absl::StrCat("pool grid ", grid_h, "x", grid_w,
                     " does not fit a field of ", height, "x", width));
  }
  std::vector<float> out;
  out.reserve(static_cast<size_t>(channels) * grid_h * grid_w);
  for (int ch = 0; ch < channels; ++ch) {
    const float* plane = values + ch * channel_stride;
    for (int gy = 0; gy < grid_h; ++gy) {
      // torch: start = floor(i*H/g), end = ceil((i+1)*H/g).
      const int y0 = (gy * height) / grid_h;
      const int y1 = ((gy + 1) * height + grid_h - 1) / grid_h;
      for (int gx = 0; gx < grid_w; ++gx) {
        const int x0 = (gx * width) / grid_w;
        const int x1 = ((gx + 1) * width + grid_w - 1) / grid_w;
        double sum = 0.0;
        for (int y = y0; y < y1; ++y) {
          for (int x = x0; x < x1; ++x) {
            sum += plane[(static_cast<int64_t>(y) * width + x) * pixel_stride];
          }
        }
        out.push_back(static_cast<float>(sum / ((y1 - y0) * (x1 - x0))));
      }
    }
  }
  return out;
}

absl::StatusOr<std::vector<float>> PoolFeatures(const DepthOutput& output,
                                                int grid_h, int grid_w) {
  return AdaptiveAveragePool(
      output.features.data(), output.channels, output.height, output.width,
      static_cast<int64_t>(output.height) * output.width, 1, grid_h, grid_w);
}

}  // namespace transeg::sde
