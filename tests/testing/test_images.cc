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

std::string NoiseJpeg(int width, int height, uint64_t seed) {
  cv::Mat image(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  std::vector<uchar> buffer;
  cv::imencode(".jpg", image, buffer, {cv::IMWRITE_JPEG_QUALITY, 90});
  return std::string(buffer.begin(), buffer.end());
}

std::string CutJpeg(const std::string& jpeg, size_t kept) {
  return jpeg.substr(0, kept);
}

std::string JpegHeadersOnly(const std::string& jpeg) {
  // SOS: 0xFFDA, then its 16-bit length (which counts itself).
  const size_t sos = jpeg.find("\xFF\xDA");
  if (sos == std::string::npos || sos + 4 > jpeg.size()) return jpeg;
  const size_t length = (static_cast<uint8_t>(jpeg[sos + 2]) << 8) |
                        static_cast<uint8_t>(jpeg[sos + 3]);
  return jpeg.substr(0, sos + 2 + length);
}

std::string JpegDeclaring(std::string jpeg, int width, int height) {
  // SOF0: 0xFFC0, length (2), precision (1), height (2), width (2).
  const size_t sof = jpeg.find("\xFF\xC0");
  if (sof == std::string::npos || sof + 9 > jpeg.size()) return jpeg;
  jpeg[sof + 5] = static_cast<char>(height >> 8);
  jpeg[sof + 6] = static_cast<char>(height & 0xFF);
  jpeg[sof + 7] = static_cast<char>(width >> 8);
  jpeg[sof + 8] = static_cast<char>(width & 0xFF);
  return jpeg;
}

}  // namespace transeg::testing
