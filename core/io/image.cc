#include "core/io/image.h"

#include <fstream>
#include <sstream>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"

namespace transeg::io {

ImageFormat SniffImageFormat(std::string_view bytes) {
  static constexpr std::string_view kJpegMagic("\xFF\xD8\xFF", 3);
  static constexpr std::string_view kPngMagic("\x89PNG\r\n\x1A\n", 8);
  if (bytes.starts_with(kJpegMagic)) return ImageFormat::kJpeg;
  if (bytes.starts_with(kPngMagic)) return ImageFormat::kPng;
  return ImageFormat::kUnknown;
}

const char* ImageFormatName(ImageFormat format) {
  switch (format) {
    case ImageFormat::kJpeg:
      return "jpeg";
    case ImageFormat::kPng:
      return "png";
    case ImageFormat::kUnknown:
      break;
  }
  return "unknown";
}

absl::StatusOr<cv::Mat> DecodeImage(std::string_view bytes) {
  if (bytes.empty()) return absl::InvalidArgumentError("image is empty");
  if (SniffImageFormat(bytes) == ImageFormat::kUnknown) {
    return absl::InvalidArgumentError(
        "image is neither JPEG nor PNG (unrecognised magic bytes)");
  }
  // imdecode wants a Mat header over the bytes; it does not modify them.
  const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8UC1,
                       const_cast<char*>(bytes.data()));
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(buffer, cv::IMREAD_ANYDEPTH | cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("image does not decode: ", e.what()));
  }
  if (decoded.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(ImageFormatName(SniffImageFormat(bytes)),
                     " image does not decode (truncated or corrupt)"));
  }
  if (decoded.depth() != CV_8U) {
    // 16-bit PNG: keep the high byte, as 8-bit viewers do.
    decoded.convertTo(decoded, CV_8U, 1.0 / 257.0);
  }
  return decoded;
}

absl::StatusOr<std::string> ReadFileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) {
      return absl::NotFoundError(absl::StrCat(path.string(), ": no such file"));
    }
    return absl::InternalError(absl::StrCat(path.string(), ": cannot open"));
  }
  std::ostringstream contents;
  contents << in.rdbuf();
  if (in.bad()) {
    return absl::InternalError(absl::StrCat(path.string(), ": read failed"));
  }
  return std::move(contents).str();
}

absl::StatusOr<cv::Mat> ReadImageFile(const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes, ReadFileBytes(path));
  absl::StatusOr<cv::Mat> image = DecodeImage(bytes);
  if (!image.ok()) {
    return absl::Status(
        image.status().code(),
        absl::StrCat(path.string(), ": ", image.status().message()));
  }
  return image;
}

}  // namespace transeg::io
