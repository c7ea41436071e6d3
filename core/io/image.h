// File: core/io/image.h
//
// Encoded-image decoding shared by ingest, datasets and the CLI. Frames enter
// the system as encoded JPEG or PNG bytes; these functions turn them into
// 8-bit BGR cv::Mat (OpenCV's channel order) or fail with a precise status.
#ifndef TRANSEG_CORE_IO_IMAGE_H_
#define TRANSEG_CORE_IO_IMAGE_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace transeg::io {

enum class ImageFormat { kUnknown, kJpeg, kPng };

// Returns the container format from the leading magic bytes (no decoding).
ImageFormat SniffImageFormat(std::string_view bytes);

// "jpeg", "png" or "unknown".
const char* ImageFormatName(ImageFormat format);

// The most pixels an image may declare to be decoded: 2^27 (e.g. 16384 x
// 8192), the limit of wire label maps too. A header is a few bytes, so
// without it 200 bytes of JPEG could make a decoder allocate gigabytes.
inline constexpr int64_t kMaxImagePixels = int64_t{1} << 27;

// The default limit for camera frames (the server's --max_frame_pixels):
// 2^25 = 33,554,432 pixels, room for 8K UHD (7680 x 4320). Decoding one
// such frame takes about 100 MiB; 2^27 pixels would take 384 MiB, and a
// 72 KB JPEG can declare that many.
inline constexpr int64_t kDefaultMaxFramePixels = int64_t{1} << 25;

// Width and height as the JPEG frame header (SOFn) or PNG IHDR of `bytes`
// declares them, read without decoding.
// Errors: INVALID_ARGUMENT when `bytes` is neither JPEG nor PNG or the
// header is missing or truncated.
absl::StatusOr<cv::Size> DeclaredImageSize(std::string_view bytes);

// Decodes JPEG or PNG `bytes` into an 8-bit, 3-channel BGR image.
// Grey and 16-bit inputs are converted; alpha is dropped. A JPEG's
// entropy-coded data is checked whole first: OpenCV (through libjpeg) turns
// a truncated or damaged JPEG into a complete-looking image, grey where the
// data is missing, with only a warning on stderr. Warnings that say data is
// missing or undecodable (premature end of data segment or of file, bad
// Huffman code, lost restart markers, an inconsistent
// progression) fail the decode; harmless ones (extraneous bytes before a
// marker, which many UVC cameras write, or an unknown JFIF revision) do not.
// Errors: INVALID_ARGUMENT when `bytes` is empty, is not JPEG/PNG, declares
// more than `max_pixels` pixels (checked before any decoding; at most
// kMaxImagePixels whatever `max_pixels` says), or does not decode
// (truncated, corrupt; the message quotes libjpeg's complaint).
absl::StatusOr<cv::Mat> DecodeImage(std::string_view bytes,
                                    int64_t max_pixels = kMaxImagePixels);

// An 8-bit image (BGR, or one channel) encoded as PNG (OpenCV's default
// compression), the bytes WritePng writes.
// Errors: INTERNAL when OpenCV cannot encode it (e.g. an empty image).
absl::StatusOr<std::string> EncodePng(const cv::Mat& image);

// Writes an 8-bit image (BGR, or one channel) as PNG, replacing the file.
// Errors: INTERNAL naming the file when it cannot be written.
absl::Status WritePng(const std::filesystem::path& path, const cv::Mat& image);

// ReadFileBytes + DecodeImage; error messages name the file.
absl::StatusOr<cv::Mat> ReadImageFile(const std::filesystem::path& path);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_IMAGE_H_
