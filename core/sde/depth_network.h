// File: core/sde/depth_network.h
//
// A self-supervised depth (SDE) network, monodepth2-style ResNet encoder +
// decoder (design.md §1.2, ../shared/docs/research/ads.md), run through
// OpenCV DNN from ONNX. A small JSON config names the ONNX file, the input
// size and normalisation, and the two outputs transeg uses: the decoder
// feature map the selection descriptor Phi is pooled from (Hoyer's "u3",
// stride 8) and the sigmoid disparity ("disp", 0) the depth student learns.
//
// Config (paths relative to the config's folder):
//   {"onnx": "net.onnx", "input_width": 640, "input_height": 192,
//    "input_is_rgb": true, "scale": 0.00392156862745098,
//    "mean": [0, 0, 0], "std": [1, 1, 1],
//    "feature_output": "features", "disparity_output": "disp"}
// The network input is ((pixel * scale) - mean[c]) / std[c], NCHW float32.
#ifndef TRANSEG_CORE_SDE_DEPTH_NETWORK_H_
#define TRANSEG_CORE_SDE_DEPTH_NETWORK_H_

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"
#include "opencv2/dnn.hpp"

namespace transeg::sde {

struct DepthNetworkConfig {
  // The ONNX file (absolute, or relative to the config file's folder).
  std::filesystem::path onnx;
  // Every frame is resized (bilinear) to this before the network.
  int input_width = 640;
  int input_height = 192;
  // Channel order fed to the network (monodepth2: RGB).
  bool input_is_rgb = true;
  // Pixel value multiplier applied before mean/std (1/255: [0, 1]).
  double scale = 1.0 / 255.0;
  // Per-channel mean and std, in the network's channel order.
  std::array<double, 3> mean = {0.0, 0.0, 0.0};
  std::array<double, 3> std = {1.0, 1.0, 1.0};
  // Output names: decoder features [1, C, h, w], disparity [1, 1, H, W].
  std::string feature_output = "features";
  std::string disparity_output = "disp";

  // Parses a config file.
  // Errors: NOT_FOUND for a missing file; INVALID_ARGUMENT (file named) for
  // bad JSON, a missing or mistyped key, a size < 1, a std <= 0.
  static absl::StatusOr<DepthNetworkConfig> FromJsonFile(
      const std::filesystem::path& path);
};

// One frame through the network.
struct DepthOutput {
  // Decoder features, channel-major [channels, height, width].
  int channels = 0;
  int height = 0;
  int width = 0;
  std::vector<float> features;
  // Sigmoid disparity, CV_32FC1, at the network's output resolution.
  cv::Mat disparity;
};

class DepthNetwork {
 public:
  // Loads config.onnx with OpenCV DNN and runs one blank frame to check that
  // both named outputs exist and have the documented shapes.
  // Errors: NOT_FOUND for a missing ONNX file; INVALID_ARGUMENT for an
  // unreadable ONNX file (OpenCV's message kept), an output name the graph
  // lacks (the names it has are listed) or an output of the wrong rank.
  static absl::StatusOr<std::unique_ptr<DepthNetwork>> Create(
      const DepthNetworkConfig& config);
  // FromJsonFile + Create.
  static absl::StatusOr<std::unique_ptr<DepthNetwork>> Load(
      const std::filesystem::path& config_path);

  // Runs an 8-bit 3-channel BGR frame of any size.
  // Errors: INVALID_ARGUMENT for an empty or non-CV_8UC3 image; INTERNAL for
  // an OpenCV failure. Thread-safe: calls are serialised (cv::dnn::Net is not
  // reentrant).
  absl::StatusOr<DepthOutput> Run(const cv::Mat& bgr) const;

  const DepthNetworkConfig& config() const { return config_; }

 private:
  DepthNetwork(DepthNetworkConfig config, cv::dnn::Net net)
      : config_(std::move(config)), net_(std::move(net)) {}
  absl::StatusOr<DepthOutput> RunLocked(const cv::Mat& bgr) const;

  DepthNetworkConfig config_;
  mutable std::mutex mutex_;
  mutable cv::dnn::Net net_;
};

// torch.nn.functional.adaptive_avg_pool2d of a [channels, height, width]
// field to grid_h x grid_w (bin i covers [floor(i*H/g), ceil((i+1)*H/g))),
// flattened channel-major [channels * grid_h * grid_w]. Element (c, y, x) is
// values[c * channel_stride + (y * width + x) * pixel_stride], so both
// channel-major maps (stride h*w, 1) and row-per-position matrices (1, dim)
// are read in place.
// Errors: INVALID_ARGUMENT for a grid < 1 or larger than the field.
absl::StatusOr<std::vector<float>> AdaptiveAveragePool(
    const float* values, int channels, int height, int width,
    int64_t channel_stride, int64_t pixel_stride, int grid_h, int grid_w);

// Hoyer's descriptor before standardisation: AdaptiveAveragePool of the
// decoder features (he uses 4 x 8).
// Errors: those of AdaptiveAveragePool.
absl::StatusOr<std::vector<float>> PoolFeatures(const DepthOutput& output,
                                                int grid_h, int grid_w);

}  // namespace transeg::sde

#endif  // TRANSEG_CORE_SDE_DEPTH_NETWORK_H_
