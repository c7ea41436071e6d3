#include "tests/testing/test_images.h"

#include <vector>

#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"

namespace transeg::testing {

std::string NoisePng(int width, int height, uint64_t seed) {
  cv::Mat image(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  std::vector<uchar> buffer;
  cv::imencode(".png", image, buffer);
  return std::string(buffer.begin(), buffer.end());
}

std::string GreyPng(int width, int height, int value) {
  std::vector<uchar> buffer;
  cv::imencode(".png", cv::Mat(height, width, CV_8UC1, cv::Scalar(value)),
               buffer);
  return std::string(buffer.begin(), buffer.end());
}

}  // namespace transeg::testing
