#include "core/data/label_png.h"

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <string>

#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"

namespace transeg::data {
namespace {

// libpng reports errors by longjmp. Everything the jump must not skip the
// destructor of lives in this POD-only state or in caller-owned objects
// constructed before setjmp, so the jump is well defined.
struct PngIo {
  const unsigned char* data;
  size_t size;
  size_t pos;
  char message[256];
};

void ReadFromMemory(png_structp png, png_bytep out, png_size_t length) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  if (length > io->size - io->pos) png_error(png, "truncated PNG data");
  std::memcpy(out, io->data + io->pos, length);
  io->pos += length;
}

void OnPngError(png_structp png, png_const_charp message) {
  auto* io = static_cast<PngIo*>(png_get_error_ptr(png));
  std::snprintf(io->message, sizeof(io->message), "%s", message);
  png_longjmp(png, 1);
}

void OnPngWarning(png_structp, png_const_charp) {}

// Returns "" on success, otherwise the reason. `out` and `rows` are
// caller-owned so that no C++ object is constructed after setjmp.
std::string DecodeInto(std::string_view bytes, IndexedLabels* out,
                       std::vector<png_bytep>* rows) {
  PngIo io{reinterpret_cast<const unsigned char*>(bytes.data()),
           bytes.size(),
           0,
           {0}};
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io,
                                           OnPngError, OnPngWarning);
  if (png == nullptr) return "out of memory";
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return "out of memory";
  }
  // Read into locals that survive the jump: only ints and pointers.
  const char* failure = nullptr;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return io.message[0] != '\0' ? io.message : "corrupt PNG";
  }
  png_set_read_fn(png, &io, ReadFromMemory);
  png_read_info(png, info);
  const int color_type = png_get_color_type(png, info);
  const int bit_depth = png_get_bit_depth(png, info);
  const png_uint_32 width = png_get_image_width(png, info);
  const png_uint_32 height = png_get_image_height(png, info);
  if (color_type != PNG_COLOR_TYPE_GRAY &&
      color_type != PNG_COLOR_TYPE_PALETTE) {
    failure = "PNG holds colour or alpha samples, not ids";
  } else if (bit_depth > 8) {
    failure = "16-bit PNG, expected 8-bit ids";
  } else if (uint64_t{width} * height > uint64_t{io::kMaxImagePixels}) {
    // Before the allocation below: IHDR is 25 bytes, the map it declares
    // could be terabytes (same limit as DecodeImage).
    static_assert(io::kMaxImagePixels == int64_t{1} << 27,
                  "the message below names the limit");
    failure = "PNG declares more pixels than the limit of 2^27";
  }
  if (failure != nullptr) {
    png_destroy_read_struct(&png, &info, nullptr);
    return failure;
  }
  // Sub-byte depths are unpacked to one byte per pixel without rescaling,
  // so a 1-bit mask reads as {0,1} (the stored value), not {0,255}.
  if (bit_depth < 8) png_set_packing(png);
  png_read_update_info(png, info);
  out->ids.create(static_cast<int>(height), static_cast<int>(width), CV_8UC1);
  rows->resize(height);
  for (png_uint_32 y = 0; y < height; ++y) {
    (*rows)[y] = out->ids.ptr<png_byte>(static_cast<int>(y));
  }
  png_read_image(png, rows->data());
  png_read_end(png, nullptr);
  if (color_type == PNG_COLOR_TYPE_PALETTE) {
    png_colorp colours = nullptr;
    int count = 0;
    if (png_get_PLTE(png, info, &colours, &count) == PNG_INFO_PLTE) {
      out->palette.resize(static_cast<size_t>(count));
      for (int i = 0; i < count; ++i) {
        out->palette[i] = {colours[i].red, colours[i].green, colours[i].blue};
      }
    }
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return "";
}

struct PngWriteState {
  FILE* file;
  char message[256];
};

void OnPngWriteError(png_structp png, png_const_charp message) {
  auto* state = static_cast<PngWriteState*>(png_get_error_ptr(png));
  std::snprintf(state->message, sizeof(state->message), "%s", message);
  png_longjmp(png, 1);
}

std::string EncodeTo(FILE* file, const cv::Mat& ids,
                     const std::vector<png_color>& colours,
                     std::vector<png_bytep>* rows) {
  PngWriteState state{file, {0}};
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &state,
                                            OnPngWriteError, OnPngWarning);
  if (png == nullptr) return "out of memory";
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    return "out of memory";
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return state.message[0] != '\0' ? state.message : "PNG write failed";
  }
  png_init_io(png, file);
  png_set_IHDR(png, info, static_cast<png_uint_32>(ids.cols),
               static_cast<png_uint_32>(ids.rows), 8,
               colours.empty() ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_PALETTE,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  if (!colours.empty()) {
    png_set_PLTE(png, info, colours.data(), static_cast<int>(colours.size()));
  }
  png_write_info(png, info);
  png_write_image(png, rows->data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return "";
}

}  // namespace

absl::StatusOr<IndexedLabels> DecodeIndexedPng(std::string_view bytes) {
  if (io::SniffImageFormat(bytes) != io::ImageFormat::kPng) {
    return absl::InvalidArgumentError("label file is not a PNG");
  }
  IndexedLabels labels;
  std::vector<png_bytep> rows;
  const std::string error = DecodeInto(bytes, &labels, &rows);
  if (!error.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("label PNG: ", error));
  }
  return labels;
}

absl::StatusOr<IndexedLabels> ReadIndexedPng(
    const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes, io::ReadFileBytes(path));
  absl::StatusOr<IndexedLabels> labels = DecodeIndexedPng(bytes);
  if (!labels.ok()) {
    return absl::Status(labels.status().code(),
                        absl::StrCat(path.string(), ": ",
                                     std::string(labels.status().message())));
  }
  return labels;
}

absl::Status WriteIndexedPng(const std::filesystem::path& path,
                             const cv::Mat& ids,
                             const std::vector<Rgb>& palette) {
  if (ids.empty() || ids.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": label map must be non-empty CV_8UC1"));
  }
  if (palette.size() > 256) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": palette has ", palette.size(),
                     " entries, at most 256"));
  }
  const cv::Mat contiguous = ids.isContinuous() ? ids : ids.clone();
  std::vector<png_color> colours(palette.size());
  for (size_t i = 0; i < palette.size(); ++i) {
    colours[i] = {palette[i][0], palette[i][1], palette[i][2]};
  }
  std::vector<png_bytep> rows(static_cast<size_t>(contiguous.rows));
  for (int y = 0; y < contiguous.rows; ++y) {
    rows[y] = const_cast<png_bytep>(contiguous.ptr<png_byte>(y));
  }
  FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) {
    return absl::InternalError(
        absl::StrCat(path.string(), ": cannot open for writing"));
  }
  const std::string error = EncodeTo(file, contiguous, colours, &rows);
  const bool closed = std::fclose(file) == 0;
  if (!error.empty() || !closed) {
    return absl::InternalError(
        absl::StrCat(path.string(),
                     ": PNG write failed: ", error.empty() ? "close" : error));
  }
  return absl::OkStatus();
}

const std::vector<Rgb>& DavisPalette() {
  // davis2017-evaluation utils.color_map: bits of the index are spread over
  // the three channels from the most significant bit down (PASCAL VOC).
  static const std::vector<Rgb>* const palette = [] {
    auto* colours = new std::vector<Rgb>(256);
    for (int i = 0; i < 256; ++i) {
      int r = 0, g = 0, b = 0, c = i;
      for (int j = 0; j < 8; ++j) {
        r |= ((c >> 0) & 1) << (7 - j);
        g |= ((c >> 1) & 1) << (7 - j);
        b |= ((c >> 2) & 1) << (7 - j);
        c >>= 3;
      }
      (*colours)[i] = {static_cast<std::uint8_t>(r),
                       static_cast<std::uint8_t>(g),
                       static_cast<std::uint8_t>(b)};
    }
    return colours;
  }();
  return *palette;
}

}  // namespace transeg::data
