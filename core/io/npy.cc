#include "core/io/npy.h"

#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <string_view>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/io/dtype.h"
#include "core/io/random_access_file.h"
#include "core/util/status_macros.h"

namespace transeg::io {
namespace {

constexpr std::string_view kMagic("\x93NUMPY", 6);
// numpy's format.ARRAY_ALIGN and format.GROWTH_AXIS_MAX_DIGITS.
constexpr size_t kArrayAlign = 64;
constexpr size_t kGrowthAxisMaxDigits = 21;

absl::Status HeaderError(const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat("npy header: ", why));
}

// The header is a Python dict literal, e.g.
//   {'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }
// Only the subset numpy writes is accepted: string keys, and values that are
// strings, True/False or tuples of non-negative integers.
class HeaderParser {
 public:
  explicit HeaderParser(std::string_view text) : text_(text) {}

  struct Header {
    std::optional<std::string> descr;
    std::optional<bool> fortran_order;
    std::optional<std::vector<int64_t>> shape;
  };

  absl::StatusOr<Header> Parse() {
    Header header;
    SkipSpace();
    if (!Consume('{')) return HeaderError("does not start with '{'");
    while (true) {
      SkipSpace();
      if (Consume('}')) break;
      TRANSEG_ASSIGN_OR_RETURN(std::string key, ParseString());
      SkipSpace();
      if (!Consume(':')) return HeaderError("expected ':' after a key");
      SkipSpace();
      if (key == "descr") {
        TRANSEG_ASSIGN_OR_RETURN(header.descr, ParseString());
      } else if (key == "fortran_order") {
        TRANSEG_ASSIGN_OR_RETURN(header.fortran_order, ParseBool());
      } else if (key == "shape") {
        TRANSEG_ASSIGN_OR_RETURN(header.shape, ParseShape());
      } else {
        return HeaderError(absl::StrCat("unexpected key '", key, "'"));
      }
      SkipSpace();
      if (Consume(',')) continue;
      SkipSpace();
      if (Consume('}')) break;
      return HeaderError("expected ',' or '}'");
    }
    SkipSpace();
    if (pos_ != text_.size()) return HeaderError("bytes after the dict");
    if (!header.descr || !header.fortran_order || !header.shape) {
      return HeaderError("needs the keys 'descr', 'fortran_order', 'shape'");
    }
    return header;
  }

 private:
  void SkipSpace() {
    while (pos_ < text_.size() &&
           (text_[pos_] == ' ' || text_[pos_] == '\n' || text_[pos_] == '\t' ||
            text_[pos_] == '\r')) {
      ++pos_;
    }
  }
  bool Consume(char c) {
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  bool ConsumeWord(std::string_view word) {
    if (text_.substr(pos_, word.size()) == word) {
      pos_ += word.size();
      return true;
    }
    return false;
  }

  absl::StatusOr<std::string> ParseString() {
    if (pos_ >= text_.size() || (text_[pos_] != '\'' && text_[pos_] != '"')) {
      return HeaderError("expected a quoted string");
    }
    const char quote = text_[pos_++];
    const size_t end = text_.find(quote, pos_);
    if (end == std::string_view::npos)
      return HeaderError("unterminated string");
    std::string value(text_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return value;
  }

  absl::StatusOr<bool> ParseBool() {
    if (ConsumeWord("True")) return true;
    if (ConsumeWord("False")) return false;
    return HeaderError("'fortran_order' must be True or False");
  }

  absl::StatusOr<std::vector<int64_t>> ParseShape() {
    if (!Consume('(')) return HeaderError("'shape' must be a tuple");
    std::vector<int64_t> shape;
    while (true) {
      SkipSpace();
      if (Consume(')')) break;
      if (pos_ >= text_.size() || text_[pos_] < '0' || text_[pos_] > '9') {
        return HeaderError("'shape' must hold non-negative integers");
      }
      int64_t dim = 0;
      while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
        if (dim > (std::numeric_limits<int64_t>::max() - 9) / 10) {
          return HeaderError("a dimension overflows int64");
        }
        dim = dim * 10 + (text_[pos_++] - '0');
      }
      shape.push_back(dim);
      SkipSpace();
      if (Consume(',')) continue;
      if (Consume(')')) break;
      return HeaderError("expected ',' or ')' in 'shape'");
    }
    return shape;
  }

  std::string_view text_;
  size_t pos_ = 0;
};

absl::StatusOr<DType> ParseDescr(const std::string& descr) {
  if (descr.size() < 3) {
    return HeaderError(absl::StrCat("unsupported dtype '", descr, "'"));
  }
  const char order = descr[0];
  const std::string type = descr.substr(1);
  if (order == '>') {
    return HeaderError(absl::StrCat("big-endian dtype '", descr,
                                    "' is not supported; save little-endian"));
  }
  struct Known {
    const char* type;
    DType dtype;
  };
  static constexpr Known kKnown[] = {
      {"f4", DType::kF32}, {"f8", DType::kF64}, {"f2", DType::kF16},
      {"i8", DType::kI64}, {"i4", DType::kI32}, {"i2", DType::kI16},
      {"i1", DType::kI8},  {"u1", DType::kU8},  {"b1", DType::kBool},
  };
  for (const Known& known : kKnown) {
    if (type != known.type) continue;
    const bool one_byte = DTypeSize(known.dtype) == 1;
    // numpy writes '|' for one-byte types and '<' for wider ones; '=' is
    // native order, little-endian on every supported host.
    if (order == '<' || order == '=' || (order == '|' && one_byte)) {
      return known.dtype;
    }
  }
  return HeaderError(
      absl::StrCat("unsupported dtype '", descr,
                   "' (want <f4 <f8 <f2 <i8 <i4 <i2 |i1 |u1 |b1)"));
}

std::string ShapeRepr(const std::vector<int64_t>& shape) {
  // Python's repr of a tuple: (), (3,), (3, 4).
  if (shape.size() == 1) return absl::StrCat("(", shape[0], ",)");
  return absl::StrCat("(", absl::StrJoin(shape, ", "), ")");
}

// Reorders `fortran` (column-major, first index fastest) into C order.
void FortranToC(const std::vector<int64_t>& shape,
                const std::vector<float>& fortran, float* out) {
  const size_t rank = shape.size();
  std::vector<int64_t> fstride(rank, 1);
  for (size_t k = 1; k < rank; ++k) fstride[k] = fstride[k - 1] * shape[k - 1];
  std::vector<int64_t> index(rank, 0);
  const int64_t n = static_cast<int64_t>(fortran.size());
  int64_t src = 0;
  for (int64_t c = 0; c < n; ++c) {
    out[c] = fortran[src];
    // Odometer over the C-order index, last dimension fastest.
    for (size_t k = rank; k-- > 0;) {
      if (++index[k] < shape[k]) {
        src += fstride[k];
        break;
      }
      src -= (shape[k] - 1) * fstride[k];
      index[k] = 0;
    }
  }
}

}  // namespace

absl::StatusOr<Tensor> ParseNpy(const std::string& bytes) {
  if (bytes.size() < 10 || std::string_view(bytes).substr(0, 6) != kMagic) {
    return absl::InvalidArgumentError("not a .npy file (bad magic)");
  }
  const uint8_t major = static_cast<uint8_t>(bytes[6]);
  size_t header_len;
  size_t prefix;
  if (major == 1) {
    header_len = static_cast<uint8_t>(bytes[8]) |
                 (static_cast<size_t>(static_cast<uint8_t>(bytes[9])) << 8);
    prefix = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return absl::DataLossError("npy header truncated");
    header_len = 0;
    for (int i = 0; i < 4; ++i) {
      header_len |= static_cast<size_t>(static_cast<uint8_t>(bytes[8 + i]))
                    << (8 * i);
    }
    prefix = 12;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("unsupported .npy format version ", major, ".",
                     static_cast<int>(static_cast<uint8_t>(bytes[7]))));
  }
  if (header_len > bytes.size() - prefix) {
    return absl::DataLossError(absl::StrCat(
        "npy header claims ", header_len, " bytes but the file has ",
        bytes.size() - prefix, " after the prefix (truncated?)"));
  }
  HeaderParser parser(std::string_view(bytes).substr(prefix, header_len));
  TRANSEG_ASSIGN_OR_RETURN(HeaderParser::Header header, parser.Parse());
  TRANSEG_ASSIGN_OR_RETURN(const DType dtype, ParseDescr(*header.descr));

  Tensor tensor;
  tensor.stored_dtype = dtype;
  tensor.shape = *header.shape;
  const size_t element_size = DTypeSize(dtype);
  int64_t count = 1;
  for (int64_t dim : tensor.shape) {
    if (dim != 0 && count > std::numeric_limits<int64_t>::max() / 16 / dim) {
      return HeaderError(absl::StrCat("shape ", ShapeRepr(tensor.shape),
                                      " has too many elements"));
    }
    count *= dim;
  }
  const size_t data_offset = prefix + header_len;
  const size_t data_bytes = static_cast<size_t>(count) * element_size;
  if (bytes.size() - data_offset != data_bytes) {
    return absl::DataLossError(absl::StrCat(
        "npy data is ", bytes.size() - data_offset, " bytes but shape ",
        ShapeRepr(tensor.shape), " of ", DTypeName(dtype), " needs ",
        data_bytes,
        bytes.size() - data_offset < data_bytes ? " (truncated)" : ""));
  }
  tensor.values.resize(static_cast<size_t>(count));
  const char* data = bytes.data() + data_offset;
  if (*header.fortran_order && tensor.shape.size() > 1) {
    std::vector<float> fortran(static_cast<size_t>(count));
    DecodeToFloat(dtype, data, count, fortran.data());
    FortranToC(tensor.shape, fortran, tensor.values.data());
  } else {
    DecodeToFloat(dtype, data, count, tensor.values.data());
  }
  return tensor;
}

absl::StatusOr<Tensor> ReadNpy(const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> file,
                           RandomAccessFile::Open(path));
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                           file->ReadString(0, file->size(), "npy file"));
  absl::StatusOr<Tensor> tensor = ParseNpy(bytes);
  if (!tensor.ok()) return WithPath(tensor.status(), path.string());
  return tensor;
}

absl::StatusOr<std::string> EncodeNpy(const std::vector<int64_t>& shape,
                                      const float* data) {
  int64_t count = 1;
  for (int64_t dim : shape) {
    if (dim < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("npy shape has a negative dimension: ", dim));
    }
    count *= dim;
  }
  // numpy's _write_array_header: keys sorted, then spare spaces so the first
  // dimension can grow in place, then padding to ARRAY_ALIGN with a final
  // newline counted in the header.
  std::string header = absl::StrCat(
      "{'descr': '<f4', 'fortran_order': False, 'shape': ", ShapeRepr(shape),
      ", }");
  if (!shape.empty()) {
    header.append(kGrowthAxisMaxDigits - absl::StrCat(shape[0]).size(), ' ');
  }
  const size_t unpadded = kMagic.size() + 4 + header.size() + 1;
  // Like numpy, a header already aligned still gets a full ARRAY_ALIGN pad.
  header.append(kArrayAlign - unpadded % kArrayAlign, ' ');
  header.push_back('\n');
  if (header.size() > 0xFFFF) {
    return absl::InvalidArgumentError("npy header too long for version 1.0");
  }
  std::string out(kMagic);
  out.push_back('\x01');
  out.push_back('\x00');
  out.push_back(static_cast<char>(header.size() & 0xFF));
  out.push_back(static_cast<char>(header.size() >> 8));
  out += header;
  out.append(reinterpret_cast<const char*>(data),
             static_cast<size_t>(count) * sizeof(float));
  return out;
}

absl::Status WriteNpy(const std::filesystem::path& path,
                      const std::vector<int64_t>& shape, const float* data) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string bytes, EncodeNpy(shape, data));
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) {
    return absl::InternalError(absl::StrCat(path.string(), ": write failed"));
  }
  return absl::OkStatus();
}

}  // namespace transeg::io
