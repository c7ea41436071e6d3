#include "core/io/image.h"

#include <algorithm>
#include <csetjmp>
#include <cstdio>
#include <vector>

// libjpeg's headers need FILE and size_t declared before them.
#include <jerror.h>
#include <jpeglib.h>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/io/file.h"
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

namespace {

uint32_t BigEndian16(std::string_view bytes, size_t at) {
  return (uint32_t{static_cast<uint8_t>(bytes[at])} << 8) |
         static_cast<uint8_t>(bytes[at + 1]);
}

uint32_t BigEndian32(std::string_view bytes, size_t at) {
  return (BigEndian16(bytes, at) << 16) | BigEndian16(bytes, at + 2);
}

// The first SOFn segment's size, walking the markers the way libjpeg's
// next_marker does (bytes between segments are skipped, 0xFF fill bytes
// too). SOFn are 0xC0-0xCF except DHT (C4), JPG (C8) and DAC (CC); the
// segment is length (2), precision (1), height (2), width (2).
absl::StatusOr<cv::Size> JpegFrameSize(std::string_view bytes) {
  size_t at = 2;  // after SOI
  while (at < bytes.size()) {
    if (static_cast<uint8_t>(bytes[at]) != 0xFF) {
      ++at;
      continue;
    }
    while (at < bytes.size() && static_cast<uint8_t>(bytes[at]) == 0xFF) ++at;
    if (at >= bytes.size()) break;
    const uint8_t marker = static_cast<uint8_t>(bytes[at++]);
    // Markers without a segment: TEM, RSTn, SOI.
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;
    if (marker == 0xD9 || marker == 0xDA) break;  // EOI / SOS before a frame
    if (at + 2 > bytes.size()) break;
    const uint32_t length = BigEndian16(bytes, at);
    if (length < 2) break;
    const bool frame = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 &&
                       marker != 0xC8 && marker != 0xCC;
    if (frame) {
      if (length < 7 || at + 7 > bytes.size()) break;
      return cv::Size(static_cast<int>(BigEndian16(bytes, at + 5)),
                      static_cast<int>(BigEndian16(bytes, at + 3)));
    }
    at += length;
  }
  return absl::InvalidArgumentError("JPEG has no complete frame header");
}

// libjpeg's error manager for CheckJpegData: a fatal error jumps back out
// of libjpeg; a warning that means lost data is kept (the first one) and
// fails the check.
struct JpegErrors {
  jpeg_error_mgr manager;  // first: libjpeg casts its pointer to this
  std::jmp_buf escape;
  bool corrupt = false;
  char message[JMSG_LENGTH_MAX] = {};
};

bool IsDataLoss(int message_code) {
  switch (message_code) {
    case JWRN_HIT_MARKER:         // premature end of data segment
    case JWRN_JPEG_EOF:           // premature end of JPEG file
    case JWRN_HUFF_BAD_CODE:      // bad Huffman code
    case JWRN_MUST_RESYNC:        // restart marker lost
    case JWRN_BOGUS_PROGRESSION:  // inconsistent progressive scans
      return true;
    default:
      return false;
  }
}

[[noreturn]] void OnJpegError(j_common_ptr info) {
  JpegErrors* errors = reinterpret_cast<JpegErrors*>(info->err);
  (*info->err->format_message)(info, errors->message);
  std::longjmp(errors->escape, 1);
}

void OnJpegMessage(j_common_ptr info, int level) {
  if (level >= 0) return;  // trace messages
  JpegErrors* errors = reinterpret_cast<JpegErrors*>(info->err);
  if (!errors->corrupt && IsDataLoss(info->err->msg_code)) {
    errors->corrupt = true;
    (*info->err->format_message)(info, errors->message);
  }
}

// Entropy-decodes every scan of `bytes` (no IDCT, no colour conversion) and
// reads to EOI; returns libjpeg's complaint when the data is incomplete or
// damaged, else an empty string. No C++ object with a destructor lives
// across the setjmp, so the longjmp out of libjpeg skips none.
std::string JpegDataProblem(std::string_view bytes) {
  jpeg_decompress_struct info;
  JpegErrors errors;
  info.err = jpeg_std_error(&errors.manager);
  errors.manager.error_exit = OnJpegError;
  errors.manager.emit_message = OnJpegMessage;
  if (setjmp(errors.escape) != 0) {
    jpeg_destroy_decompress(&info);
    return errors.message;
  }
  jpeg_create_decompress(&info);
  jpeg_mem_src(&info, reinterpret_cast<const unsigned char*>(bytes.data()),
               static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&info, TRUE);
  jpeg_read_coefficients(&info);
  if (!errors.corrupt) jpeg_finish_decompress(&info);
  jpeg_destroy_decompress(&info);
  return errors.corrupt ? errors.message : "";
}

}  // namespace

absl::StatusOr<cv::Size> DeclaredImageSize(std::string_view bytes) {
  switch (SniffImageFormat(bytes)) {
    case ImageFormat::kJpeg:
      return JpegFrameSize(bytes);
    case ImageFormat::kPng: {
      // IHDR must come first: length (4) and "IHDR" (4) after the 8-byte
      // signature, then width (4) and height (4).
      if (bytes.size() < 24 || bytes.substr(12, 4) != "IHDR") {
        return absl::InvalidArgumentError("PNG has no IHDR header");
      }
      const uint32_t width = BigEndian32(bytes, 16);
      const uint32_t height = BigEndian32(bytes, 20);
      // PNG dimensions are at most 2^31 - 1; larger values are corrupt.
      if (width > 0x7FFFFFFFu || height > 0x7FFFFFFFu) {
        return absl::InvalidArgumentError(
            "PNG IHDR declares a dimension above 2^31 - 1");
      }
      return cv::Size(static_cast<int>(width), static_cast<int>(height));
    }
    case ImageFormat::kUnknown:
      break;
  }
  return absl::InvalidArgumentError(
      "image is neither JPEG nor PNG (unrecognised magic bytes)");
}

absl::StatusOr<cv::Mat> DecodeImage(std::string_view bytes,
                                    int64_t max_pixels) {
  if (bytes.empty()) return absl::InvalidArgumentError("image is empty");
  TRANSEG_ASSIGN_OR_RETURN(const cv::Size declared, DeclaredImageSize(bytes));
  // Checked before anything allocates the declared size.
  const int64_t limit = std::min(max_pixels, kMaxImagePixels);
  const ImageFormat format = SniffImageFormat(bytes);
  if (int64_t{declared.width} * declared.height > limit) {
    return absl::InvalidArgumentError(absl::StrCat(
        ImageFormatName(format), " image declares ", declared.width, "x",
        declared.height, " = ", int64_t{declared.width} * declared.height,
        " pixels, more than the limit of ", limit));
  }
  if (format == ImageFormat::kJpeg) {
    const std::string problem = JpegDataProblem(bytes);
    if (!problem.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("jpeg image does not decode: ", problem));
    }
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
        absl::StrCat(ImageFormatName(format),
                     " image does not decode (truncated or corrupt)"));
  }
  if (decoded.depth() != CV_8U) {
    // 16-bit PNG: keep the high byte, as 8-bit viewers do.
    decoded.convertTo(decoded, CV_8U, 1.0 / 257.0);
  }
  return decoded;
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

absl::StatusOr<std::string> EncodePng(const cv::Mat& image) {
  std::vector<uchar> bytes;
  bool encoded = false;
  try {
    encoded = !image.empty() && cv::imencode(".png", image, bytes);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("PNG encoding failed: ", e.what()));
  }
  if (!encoded) return absl::InternalError("PNG encoding failed");
  return std::string(bytes.begin(), bytes.end());
}

absl::Status WritePng(const std::filesystem::path& path, const cv::Mat& image) {
  bool written = false;
  try {
    written = cv::imwrite(path.string(), image);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat(path.string(), ": ", e.what()));
  }
  if (!written)
    return absl::InternalError(absl::StrCat(path.string(), ": write failed"));
  return absl::OkStatus();
}

}  // namespace transeg::io
