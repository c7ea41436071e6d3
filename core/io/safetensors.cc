#include "core/io/safetensors.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/io/dtype.h"
#include "core/io/random_access_file.h"
#include "core/util/status_macros.h"
#include "nlohmann/json.hpp"

namespace transeg::io {
namespace {

// The reference implementation refuses headers over 100 MB; so do we, which
// also bounds the allocation a corrupt length can cause.
constexpr uint64_t kMaxHeaderBytes = 100'000'000;

struct Entry {
  std::string name;
  DType dtype;
  std::vector<int64_t> shape;
  uint64_t begin;
  uint64_t end;
};

absl::StatusOr<DType> ParseDType(const std::string& name) {
  struct Known {
    const char* name;
    DType dtype;
  };
  static constexpr Known kKnown[] = {
      {"F32", DType::kF32},   {"F16", DType::kF16}, {"BF16", DType::kBF16},
      {"F64", DType::kF64},   {"I64", DType::kI64}, {"I32", DType::kI32},
      {"I16", DType::kI16},   {"I8", DType::kI8},   {"U8", DType::kU8},
      {"BOOL", DType::kBool},
  };
  for (const Known& known : kKnown) {
    if (name == known.name) return known.dtype;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unsupported dtype \"", name,
                   "\" (want F32 F16 BF16 F64 I64 I32 I16 I8 U8 BOOL)"));
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

absl::StatusOr<Entry> ParseEntry(const std::string& name,
                                 const nlohmann::json& info) {
  if (!info.is_object()) {
    return absl::InvalidArgumentError("header entry is not an object");
  }
  Entry entry;
  entry.name = name;
  const auto dtype = info.find("dtype");
  if (dtype == info.end() || !dtype->is_string()) {
    return absl::InvalidArgumentError("\"dtype\" missing or not a string");
  }
  TRANSEG_ASSIGN_OR_RETURN(entry.dtype, ParseDType(dtype->get<std::string>()));
  const auto shape = info.find("shape");
  if (shape == info.end() || !shape->is_array()) {
    return absl::InvalidArgumentError("\"shape\" missing or not an array");
  }
  // Element count in bytes, kept below 2^62 so products cannot overflow.
  constexpr uint64_t kLimit = uint64_t{1} << 62;
  uint64_t bytes = DTypeSize(entry.dtype);
  for (const nlohmann::json& dim : *shape) {
    if (!dim.is_number_unsigned()) {
      return absl::InvalidArgumentError(
          "\"shape\" must hold non-negative integers");
    }
    const uint64_t d = dim.get<uint64_t>();
    if (d != 0 && bytes > kLimit / d) {
      return absl::InvalidArgumentError("shape has too many elements");
    }
    bytes *= d;
    entry.shape.push_back(static_cast<int64_t>(d));
  }
  const auto offsets = info.find("data_offsets");
  if (offsets == info.end() || !offsets->is_array() || offsets->size() != 2 ||
      !(*offsets)[0].is_number_unsigned() ||
      !(*offsets)[1].is_number_unsigned()) {
    return absl::InvalidArgumentError(
        "\"data_offsets\" must be [begin, end] with non-negative integers");
  }
  entry.begin = (*offsets)[0].get<uint64_t>();
  entry.end = (*offsets)[1].get<uint64_t>();
  if (entry.end < entry.begin) {
    return absl::InvalidArgumentError(absl::StrCat(
        "data_offsets [", entry.begin, ", ", entry.end, "] end before begin"));
  }
  if (entry.end - entry.begin != bytes) {
    return absl::DataLossError(absl::StrCat(
        "data_offsets [", entry.begin, ", ", entry.end, "] hold ",
        entry.end - entry.begin, " bytes but ", DTypeName(entry.dtype),
        " shape ", ShapeString(entry.shape), " needs ", bytes));
  }
  return entry;
}

absl::Status Annotate(const absl::Status& status, const std::string& prefix) {
  return absl::Status(status.code(),
                      absl::StrCat(prefix, std::string(status.message())));
}

absl::StatusOr<TensorMap> ReadOpenFile(const RandomAccessFile& file) {
  char length_bytes[8];
  TRANSEG_RETURN_IF_ERROR(file.ReadAt(0, 8, length_bytes, "header length"));
  uint64_t header_len = 0;
  std::memcpy(&header_len, length_bytes, 8);
  if (header_len > kMaxHeaderBytes) {
    return absl::DataLossError(absl::StrCat("header length ", header_len,
                                            " exceeds the 100 MB limit"));
  }
  if (header_len > file.size() - 8) {
    return absl::DataLossError(absl::StrCat(
        "header length ", header_len, " runs past the end of the file (",
        file.size(), " bytes; truncated?)"));
  }
  TRANSEG_ASSIGN_OR_RETURN(const std::string header_text,
                           file.ReadString(8, header_len, "JSON header"));
  const nlohmann::json header =
      nlohmann::json::parse(header_text, /*cb=*/nullptr,
                            /*allow_exceptions=*/false);
  if (header.is_discarded()) {
    return absl::InvalidArgumentError("JSON header does not parse");
  }
  if (!header.is_object()) {
    return absl::InvalidArgumentError("JSON header is not an object");
  }

  std::vector<Entry> entries;
  for (const auto& [name, info] : header.items()) {
    if (name == "__metadata__") {
      if (!info.is_object()) {
        return absl::InvalidArgumentError("\"__metadata__\" is not an object");
      }
      continue;
    }
    absl::StatusOr<Entry> entry = ParseEntry(name, info);
    if (!entry.ok()) {
      return Annotate(entry.status(), absl::StrCat("tensor \"", name, "\": "));
    }
    entries.push_back(*std::move(entry));
  }

  // The tensors must tile [0, buffer size) exactly, in offset order.
  const uint64_t data_start = 8 + header_len;
  const uint64_t buffer_size = file.size() - data_start;
  std::vector<const Entry*> by_offset;
  for (const Entry& entry : entries) by_offset.push_back(&entry);
  std::sort(
      by_offset.begin(), by_offset.end(), [](const Entry* a, const Entry* b) {
        return a->begin != b->begin ? a->begin < b->begin : a->end < b->end;
      });
  uint64_t expected = 0;
  for (const Entry* entry : by_offset) {
    if (entry->end > buffer_size) {
      return absl::DataLossError(absl::StrCat(
          "tensor \"", entry->name, "\": data_offsets [", entry->begin, ", ",
          entry->end, "] run past the data buffer (", buffer_size,
          " bytes; truncated?)"));
    }
    if (entry->begin != expected) {
      return absl::InvalidArgumentError(absl::StrCat(
          "tensor \"", entry->name, "\": data_offsets [", entry->begin, ", ",
          entry->end, "] ", entry->begin < expected ? "overlap" : "leave a gap",
          " (the previous tensor ends at ", expected, ")"));
    }
    expected = entry->end;
  }
  if (expected != buffer_size) {
    return absl::DataLossError(absl::StrCat("the tensors cover ", expected,
                                            " bytes but the data "
                                            "buffer has ",
                                            buffer_size));
  }

  TensorMap tensors;
  std::vector<char> staging;
  for (const Entry& entry : entries) {
    Tensor tensor;
    tensor.stored_dtype = entry.dtype;
    tensor.shape = entry.shape;
    const int64_t count = tensor.NumElements();
    tensor.values.resize(static_cast<size_t>(count));
    const std::string what = absl::StrCat("tensor \"", entry.name, "\"");
    const uint64_t bytes = entry.end - entry.begin;
    if (entry.dtype == DType::kF32) {
      TRANSEG_RETURN_IF_ERROR(file.ReadAt(data_start + entry.begin, bytes,
                                          tensor.values.data(), what));
    } else {
      staging.resize(bytes);
      TRANSEG_RETURN_IF_ERROR(
          file.ReadAt(data_start + entry.begin, bytes, staging.data(), what));
      DecodeToFloat(entry.dtype, staging.data(), count, tensor.values.data());
    }
    tensors.emplace(entry.name, std::move(tensor));
  }
  return tensors;
}

}  // namespace

absl::StatusOr<TensorMap> ReadSafetensors(const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> file,
                           RandomAccessFile::Open(path));
  absl::StatusOr<TensorMap> tensors = ReadOpenFile(*file);
  if (!tensors.ok()) return WithPath(tensors.status(), path.string());
  return tensors;
}

absl::Status WriteSafetensors(const std::filesystem::path& path,
                              const TensorMap& tensors) {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  uint64_t offset = 0;
  for (const auto& [name, tensor] : tensors) {
    if (name == "__metadata__") {
      return absl::InvalidArgumentError(
          "a tensor may not be named \"__metadata__\"");
    }
    if (static_cast<int64_t>(tensor.values.size()) != tensor.NumElements()) {
      return absl::InvalidArgumentError(
          absl::StrCat("tensor \"", name, "\": ", tensor.values.size(),
                       " values for shape ", ShapeString(tensor.shape)));
    }
    const uint64_t bytes = tensor.values.size() * sizeof(float);
    header[name] = {{"dtype", "F32"},
                    {"shape", tensor.shape},
                    {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');
  const uint64_t header_len = text.size();
  char length_bytes[8];
  std::memcpy(length_bytes, &header_len, 8);

  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(length_bytes, 8);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  for (const auto& [name, tensor] : tensors) {
    out.write(
        reinterpret_cast<const char*>(tensor.values.data()),
        static_cast<std::streamsize>(tensor.values.size() * sizeof(float)));
  }
  out.close();
  if (!out) {
    return absl::InternalError(absl::StrCat(path.string(), ": write failed"));
  }
  return absl::OkStatus();
}

}  // namespace transeg::io
