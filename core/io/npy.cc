#include "core/io/npy.h"

#include <algorithm>
#include <array>
#include <cstring>
#include <fstream>
#include <limits>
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
// numpy 2's NPY_MAXDIMS; more dimensions are rejected.
constexpr size_t kMaxRank = 64;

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
    std::string descr;
    bool fortran_order = false;
    std::vector<int64_t> shape;
    unsigned keys_seen = 0;  // bit mask: descr 1, fortran_order 2, shape 4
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
        header.keys_seen |= 1;
      } else if (key == "fortran_order") {
        TRANSEG_ASSIGN_OR_RETURN(header.fortran_order, ParseBool());
        header.keys_seen |= 2;
      } else if (key == "shape") {
        TRANSEG_ASSIGN_OR_RETURN(header.shape, ParseShape());
        header.keys_seen |= 4;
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
    if (header.keys_seen != 7) {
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
// REQUIRES: shape.size() <= kMaxRank.
void FortranToC(const std::vector<int64_t>& shape,
                const std::vector<float>& fortran, float* out) {
  const size_t rank = shape.size();
  std::array<int64_t, kMaxRank> fstride;
  std::array<int64_t, kMaxRank> index{};
  fstride[0] = 1;
  for (size_t k = 1; k < rank; ++k) fstride[k] = fstride[k - 1] * shape[k - 1];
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

// Where the header and data of a .npy file are and what they hold.
struct Layout {
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;
  bool fortran_order = false;
  int64_t count = 0;         // elements
  uint64_t data_offset = 0;  // bytes from the start of the file
};

struct Prefix {
  size_t size;        // magic, version and header length field
  size_t header_len;  // the dict that follows
};

// Parses the magic, version and header length from the first bytes of the
// file (`head` holds at least 12 bytes or the whole file).
absl::StatusOr<Prefix> ParsePrefix(std::string_view head) {
  if (head.size() < 10 || head.substr(0, 6) != kMagic) {
    return absl::InvalidArgumentError("not a .npy file (bad magic)");
  }
  const auto byte = [&](size_t i) {
    return static_cast<size_t>(static_cast<uint8_t>(head[i]));
  };
  const size_t major = byte(6);
  if (major == 1) return Prefix{10, byte(8) | (byte(9) << 8)};
  if (major == 2 || major == 3) {
    if (head.size() < 12) return absl::DataLossError("npy header truncated");
    return Prefix{
        12, byte(8) | (byte(9) << 8) | (byte(10) << 16) | (byte(11) << 24)};
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unsupported .npy format version ", major, ".", byte(7)));
}

// Parses and checks the header in `head` (the file's first bytes, at least
// through the header) against the file's total size.
absl::StatusOr<Layout> ParseLayout(std::string_view head, uint64_t file_size) {
  TRANSEG_ASSIGN_OR_RETURN(const Prefix prefix, ParsePrefix(head));
  if (prefix.header_len > file_size - prefix.size ||
      prefix.header_len > head.size() - prefix.size) {
    return absl::DataLossError(absl::StrCat(
        "npy header claims ", prefix.header_len, " bytes but the file has ",
        file_size - prefix.size, " after the prefix (truncated?)"));
  }
  HeaderParser parser(head.substr(prefix.size, prefix.header_len));
  TRANSEG_ASSIGN_OR_RETURN(HeaderParser::Header header, parser.Parse());
  Layout layout;
  TRANSEG_ASSIGN_OR_RETURN(layout.dtype, ParseDescr(header.descr));
  layout.shape = std::move(header.shape);
  if (layout.shape.size() > kMaxRank) {
    return HeaderError(absl::StrCat(layout.shape.size(),
                                    " dimensions; at most 64 are supported"));
  }
  layout.fortran_order = header.fortran_order && layout.shape.size() > 1;
  layout.count = 1;
  for (int64_t dim : layout.shape) {
    if (dim != 0 &&
        layout.count > std::numeric_limits<int64_t>::max() / 16 / dim) {
      return HeaderError(absl::StrCat("shape ", ShapeRepr(layout.shape),
                                      " has too many elements"));
    }
    layout.count *= dim;
  }
  layout.data_offset = prefix.size + prefix.header_len;
  const uint64_t data_bytes =
      static_cast<uint64_t>(layout.count) * DTypeSize(layout.dtype);
  const uint64_t have = file_size - layout.data_offset;
  if (have != data_bytes) {
    return absl::DataLossError(absl::StrCat(
        "npy data is ", have, " bytes but shape ", ShapeRepr(layout.shape),
        " of ", DTypeName(layout.dtype), " needs ", data_bytes,
        have < data_bytes ? " (truncated)" : ""));
  }
  return layout;
}

// Converts the data bytes described by `layout` into a C-order tensor.
Tensor Decode(const Layout& layout, const char* data) {
  Tensor tensor;
  tensor.stored_dtype = layout.dtype;
  tensor.shape = layout.shape;
  tensor.values.resize(static_cast<size_t>(layout.count));
  if (layout.fortran_order) {
    std::vector<float> fortran(static_cast<size_t>(layout.count));
    DecodeToFloat(layout.dtype, data, layout.count, fortran.data());
    FortranToC(tensor.shape, fortran, tensor.values.data());
  } else {
    DecodeToFloat(layout.dtype, data, layout.count, tensor.values.data());
  }
  return tensor;
}

}  // namespace

absl::StatusOr<Tensor> ParseNpy(const std::string& bytes) {
  TRANSEG_ASSIGN_OR_RETURN(const Layout layout,
                           ParseLayout(bytes, bytes.size()));
  return Decode(layout, bytes.data() + layout.data_offset);
}

absl::StatusOr<Tensor> ReadNpy(const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> file,
                           RandomAccessFile::Open(path));
  const auto read = [&]() -> absl::StatusOr<Tensor> {
    // Two small reads for the header, then the data in one read, straight
    // into the tensor for C-order float32.
    TRANSEG_ASSIGN_OR_RETURN(
        std::string head,
        file->ReadString(0, std::min<uint64_t>(file->size(), 12),
                         "npy prefix"));
    TRANSEG_ASSIGN_OR_RETURN(const Prefix prefix, ParsePrefix(head));
    const uint64_t head_size = std::min<uint64_t>(
        file->size(), uint64_t{prefix.size} + prefix.header_len);
    TRANSEG_ASSIGN_OR_RETURN(head,
                             file->ReadString(0, head_size, "npy header"));
    TRANSEG_ASSIGN_OR_RETURN(const Layout layout,
                             ParseLayout(head, file->size()));
    const uint64_t data_bytes = file->size() - layout.data_offset;
    if (layout.dtype == DType::kF32 && !layout.fortran_order) {
      Tensor tensor;
      tensor.shape = layout.shape;
      tensor.values.resize(static_cast<size_t>(layout.count));
      TRANSEG_RETURN_IF_ERROR(file->ReadAt(layout.data_offset, data_bytes,
                                           tensor.values.data(), "npy data"));
      return tensor;
    }
    TRANSEG_ASSIGN_OR_RETURN(
        const std::string data,
        file->ReadString(layout.data_offset, data_bytes, "npy data"));
    return Decode(layout, data.data());
  };
  absl::StatusOr<Tensor> tensor = read();
  if (!tensor.ok()) return WithPath(tensor.status(), path.string());
  return tensor;
}

namespace {

// The version 1.0 prefix and header numpy writes for a C-order float32 array
// of `shape` (numpy's _write_array_header): keys sorted, then spare spaces so
// the first dimension can grow in place, then padding to ARRAY_ALIGN with a
// final newline counted in the header.
absl::StatusOr<std::string> EncodeHeader(const std::vector<int64_t>& shape) {
  for (int64_t dim : shape) {
    if (dim < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("npy shape has a negative dimension: ", dim));
    }
  }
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
  return out + header;
}

size_t DataBytes(const std::vector<int64_t>& shape) {
  size_t count = 1;
  for (int64_t dim : shape) count *= static_cast<size_t>(dim);
  return count * sizeof(float);
}

}  // namespace

absl::StatusOr<std::string> EncodeNpy(const std::vector<int64_t>& shape,
                                      const float* data) {
  TRANSEG_ASSIGN_OR_RETURN(std::string out, EncodeHeader(shape));
  out.append(reinterpret_cast<const char*>(data), DataBytes(shape));
  return out;
}

absl::Status WriteNpy(const std::filesystem::path& path,
                      const std::vector<int64_t>& shape, const float* data) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string header, EncodeHeader(shape));
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  out.write(reinterpret_cast<const char*>(data),
            static_cast<std::streamsize>(DataBytes(shape)));
  out.close();
  if (!out) {
    return absl::InternalError(absl::StrCat(path.string(), ": write failed"));
  }
  return absl::OkStatus();
}

}  // namespace transeg::io
