#include "core/io/torch_checkpoint.h"

#include <cstring>
#include <limits>
#include <memory>
#include <set>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/io/dtype.h"
#include "core/io/pickle.h"
#include "core/io/random_access_file.h"
#include "core/io/zip_archive.h"
#include "core/util/status_macros.h"

namespace transeg::io {
namespace {

using Kind = PickleValue::Kind;

// Keys tried, in order, when the top level is a training checkpoint and no
// key was asked for. DINO saves the EMA "teacher" beside the "student".
constexpr const char* kDefaultKeys[] = {"teacher", "student", "state_dict",
                                        "model"};

// What a _rebuild_tensor_v2 call says about one tensor.
struct TensorRecord {
  DType dtype;
  std::string storage_entry;  // zip entry name of the storage
  int64_t storage_numel;
  int64_t offset;  // in elements
  std::vector<int64_t> size;
  std::vector<int64_t> stride;
};

absl::StatusOr<DType> StorageDType(const PickleValue& type) {
  struct Known {
    const char* name;
    DType dtype;
  };
  static constexpr Known kKnown[] = {
      {"FloatStorage", DType::kF32},     {"HalfStorage", DType::kF16},
      {"BFloat16Storage", DType::kBF16}, {"DoubleStorage", DType::kF64},
      {"LongStorage", DType::kI64},      {"IntStorage", DType::kI32},
      {"ShortStorage", DType::kI16},     {"CharStorage", DType::kI8},
      {"ByteStorage", DType::kU8},       {"BoolStorage", DType::kBool},
  };
  if (type.kind == Kind::kGlobal && type.text == "torch") {
    for (const Known& known : kKnown) {
      if (type.name == known.name) return known.dtype;
    }
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "unsupported storage type ", type.text, ".", type.name,
      " (want Float/Half/BFloat16/Double/Long/Int/Short/Char/Byte/Bool)"));
}

absl::StatusOr<int64_t> IntArg(const PickleRef& value, const char* what) {
  if (value == nullptr || value->kind != Kind::kInt) {
    return absl::InvalidArgumentError(absl::StrCat(what, " is not an integer"));
  }
  return value->int_value;
}

absl::StatusOr<std::vector<int64_t>> IntTupleArg(const PickleRef& value,
                                                 const char* what) {
  if (value == nullptr || value->kind != Kind::kTuple) {
    return absl::InvalidArgumentError(absl::StrCat(what, " is not a tuple"));
  }
  std::vector<int64_t> out;
  for (const PickleRef& item : value->items) {
    TRANSEG_ASSIGN_OR_RETURN(const int64_t v, IntArg(item, what));
    out.push_back(v);
  }
  return out;
}

// The tensor call behind `value` (unwrapping nn.Parameter), or null when the
// value is not a tensor.
const PickleValue* TensorCall(const PickleRef& value) {
  if (value == nullptr || value->kind != Kind::kObject) return nullptr;
  const PickleValue* call = value;
  if ((call->IsGlobal("torch._utils", "_rebuild_parameter") ||
       call->IsGlobal("torch._utils", "_rebuild_parameter_with_state")) &&
      !call->items.empty() && call->items[0] != nullptr &&
      call->items[0]->kind == Kind::kObject) {
    call = call->items[0];
  }
  if (call->IsGlobal("torch._utils", "_rebuild_tensor_v2") ||
      call->IsGlobal("torch._utils", "_rebuild_tensor")) {
    return call;
  }
  return nullptr;
}

// Parses _rebuild_tensor_v2(storage, storage_offset, size, stride, ...) with
// storage = persistent id ('storage', torch.<T>Storage, key, location, numel).
absl::StatusOr<TensorRecord> ParseTensorCall(const PickleValue& call,
                                             const std::string& prefix) {
  if (call.items.size() < 4) {
    return absl::InvalidArgumentError(
        absl::StrCat("_rebuild_tensor has ", call.items.size(),
                     " arguments, want at least 4"));
  }
  const PickleRef& storage = call.items[0];
  if (storage == nullptr || storage->kind != Kind::kPersistentId ||
      storage->items.empty() || storage->items[0]->kind != Kind::kTuple ||
      storage->items[0]->items.size() < 5) {
    return absl::InvalidArgumentError(
        "storage is not a persistent id ('storage', type, key, location, "
        "numel)");
  }
  const std::vector<PickleRef>& id = storage->items[0]->items;
  if (id[0]->kind != Kind::kString || id[0]->text != "storage" ||
      id[2]->kind != Kind::kString) {
    return absl::InvalidArgumentError(
        "storage persistent id is not ('storage', type, key, ...)");
  }
  TensorRecord record;
  TRANSEG_ASSIGN_OR_RETURN(record.dtype, StorageDType(*id[1]));
  record.storage_entry = absl::StrCat(prefix, "/data/", id[2]->text);
  TRANSEG_ASSIGN_OR_RETURN(record.storage_numel,
                           IntArg(id[4], "storage numel"));
  TRANSEG_ASSIGN_OR_RETURN(record.offset,
                           IntArg(call.items[1], "storage_offset"));
  TRANSEG_ASSIGN_OR_RETURN(record.size, IntTupleArg(call.items[2], "size"));
  TRANSEG_ASSIGN_OR_RETURN(record.stride, IntTupleArg(call.items[3], "stride"));
  if (record.size.size() != record.stride.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("size has ", record.size.size(), " dimensions but stride ",
                     record.stride.size()));
  }
  return record;
}

std::string Dims(const std::vector<int64_t>& dims) {
  return absl::StrCat("(", absl::StrJoin(dims, ", "), ")");
}

// Reads the tensors of one archive; every error is prefixed by the caller.
class CheckpointReader {
 public:
  CheckpointReader(const ZipArchive& zip, bool verify_crc)
      : zip_(zip), verify_crc_(verify_crc) {}

  absl::StatusOr<Tensor> Read(const TensorRecord& record) {
    const auto entry = zip_.entries().find(record.storage_entry);
    if (entry == zip_.entries().end()) {
      return absl::NotFoundError(
          absl::StrCat("storage entry ", record.storage_entry, " is missing"));
    }
    const size_t element_size = DTypeSize(record.dtype);
    if (record.storage_numel < 0 ||
        entry->second.size / element_size !=
            static_cast<uint64_t>(record.storage_numel) ||
        entry->second.size % element_size != 0) {
      return absl::DataLossError(absl::StrCat(
          "storage ", record.storage_entry, " has ", entry->second.size,
          " bytes but the pickle says ", record.storage_numel, " ",
          DTypeName(record.dtype), " elements"));
    }

    // Validate size/stride/offset against the storage with overflow-checked
    // arithmetic: the last element read is offset + sum((size-1)*stride).
    Tensor tensor;
    tensor.stored_dtype = record.dtype;
    tensor.shape = record.size;
    int64_t count = 1;
    int64_t last = record.offset;
    bool contiguous = true;
    int64_t expected_stride = 1;
    bool overflow = record.offset < 0;
    for (size_t k = record.size.size(); k-- > 0;) {
      const int64_t size = record.size[k];
      const int64_t stride = record.stride[k];
      if (size < 0 || stride < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("negative size or stride: size ", Dims(record.size),
                         " stride ", Dims(record.stride)));
      }
      int64_t reach;
      overflow |= __builtin_mul_overflow(count, size, &count);
      if (size > 0) {
        overflow |= __builtin_mul_overflow(size - 1, stride, &reach);
        overflow |= __builtin_add_overflow(last, reach, &last);
      }
      if (size != 1 && stride != expected_stride) contiguous = false;
      overflow |=
          __builtin_mul_overflow(expected_stride, size, &expected_stride);
    }
    if (overflow || (count > 0 && last >= record.storage_numel)) {
      return absl::DataLossError(absl::StrCat(
          "size ", Dims(record.size), " stride ", Dims(record.stride),
          " at offset ", record.offset, " reaches past its storage of ",
          record.storage_numel, " elements"));
    }
    tensor.values.resize(static_cast<size_t>(count));
    if (count == 0) return tensor;

    const std::string& name = record.storage_entry;
    const bool whole_storage =
        record.offset == 0 && contiguous && count == record.storage_numel;
    const bool check = verify_crc_ && verified_.count(name) == 0;
    if (record.dtype == DType::kF32 && contiguous &&
        (whole_storage || !check)) {
      // The common case: one read straight into the tensor.
      if (check) {
        TRANSEG_RETURN_IF_ERROR(
            zip_.ReadEntry(name, tensor.values.data(), /*verify_crc=*/true));
        verified_.insert(name);
      } else {
        TRANSEG_RETURN_IF_ERROR(zip_.ReadRange(
            name, static_cast<uint64_t>(record.offset) * element_size,
            static_cast<uint64_t>(count) * element_size, tensor.values.data()));
      }
      return tensor;
    }

    // Otherwise stage the bytes [first, last] (the whole storage when its
    // CRC is still to be checked) and decode, gathering strided views.
    const uint64_t first = check ? 0 : static_cast<uint64_t>(record.offset);
    const uint64_t end = check ? static_cast<uint64_t>(record.storage_numel)
                               : static_cast<uint64_t>(last) + 1;
    staging_.resize((end - first) * element_size);
    if (check) {
      TRANSEG_RETURN_IF_ERROR(
          zip_.ReadEntry(name, staging_.data(), /*verify_crc=*/true));
      verified_.insert(name);
    } else {
      TRANSEG_RETURN_IF_ERROR(zip_.ReadRange(name, first * element_size,
                                             staging_.size(), staging_.data()));
    }
    const char* base =
        staging_.data() +
        (static_cast<uint64_t>(record.offset) - first) * element_size;
    if (contiguous) {
      DecodeToFloat(record.dtype, base, count, tensor.values.data());
      return tensor;
    }
    // Gather element bytes in C order, then decode them in one pass.
    gathered_.resize(static_cast<size_t>(count) * element_size);
    const size_t rank = record.size.size();
    std::vector<int64_t> index(rank, 0);
    int64_t src = 0;
    for (int64_t c = 0; c < count; ++c) {
      std::memcpy(gathered_.data() + c * element_size,
                  base + src * element_size, element_size);
      for (size_t k = rank; k-- > 0;) {
        if (++index[k] < record.size[k]) {
          src += record.stride[k];
          break;
        }
        src -= (record.size[k] - 1) * record.stride[k];
        index[k] = 0;
      }
    }
    DecodeToFloat(record.dtype, gathered_.data(), count, tensor.values.data());
    return tensor;
  }

 private:
  const ZipArchive& zip_;
  bool verify_crc_;
  std::set<std::string> verified_;  // storages whose CRC has been checked
  std::vector<char> staging_;
  std::vector<char> gathered_;
};

bool HasTensorValue(const PickleValue& dict) {
  for (const auto& [key, value] : dict.entries) {
    if (TensorCall(value) != nullptr) return true;
  }
  return false;
}

std::string TopLevelKeys(const PickleValue& dict) {
  std::vector<std::string> keys;
  for (const auto& [key, value] : dict.entries) {
    if (key->kind == Kind::kString)
      keys.push_back(absl::StrCat("\"", key->text, "\""));
  }
  return absl::StrCat("[", absl::StrJoin(keys, ", "), "]");
}

absl::StatusOr<const PickleValue*> SelectDict(const PickleValue& top,
                                              const TorchReadOptions& options) {
  if (top.kind != Kind::kDict) {
    return absl::InvalidArgumentError(
        "the checkpoint's top-level object is not a dict");
  }
  if (!options.key.empty()) {
    const PickleRef value = top.Find(options.key);
    if (value == nullptr) {
      return absl::NotFoundError(absl::StrCat(
          "no key \"", options.key, "\"; top-level keys: ", TopLevelKeys(top)));
    }
    if (value->kind != Kind::kDict) {
      return absl::InvalidArgumentError(
          absl::StrCat("\"", options.key, "\" is not a dict"));
    }
    return value;
  }
  if (HasTensorValue(top)) return &top;
  for (const char* key : kDefaultKeys) {
    const PickleRef value = top.Find(key);
    if (value != nullptr && value->kind == Kind::kDict) return value;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "no dict of tensors: the top level holds none and has none of the keys "
      "teacher, student, state_dict, model; top-level keys: ",
      TopLevelKeys(top)));
}

absl::StatusOr<TensorMap> ReadArchive(const ZipArchive& zip,
                                      const TorchReadOptions& options) {
  // torch.save names entries "<archive>/..." with one top folder.
  std::vector<std::string> pickles;
  for (const auto& [name, entry] : zip.entries()) {
    const size_t slash = name.find('/');
    if (slash != std::string::npos && name.substr(slash) == "/data.pkl") {
      pickles.push_back(name);
    }
  }
  if (pickles.size() != 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "not a torch.save archive: want one <archive>/data.pkl, found ",
        pickles.size()));
  }
  const std::string prefix = pickles[0].substr(0, pickles[0].find('/'));
  const std::string byteorder_entry = absl::StrCat(prefix, "/byteorder");
  if (zip.entries().count(byteorder_entry) > 0) {
    TRANSEG_ASSIGN_OR_RETURN(const std::string byteorder,
                             zip.ReadEntryString(byteorder_entry));
    if (byteorder != "little") {
      return absl::UnimplementedError(absl::StrCat(
          "storages are \"", byteorder, "\"-endian; only little is supported"));
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(const std::string pickle,
                           zip.ReadEntryString(pickles[0]));
  TRANSEG_ASSIGN_OR_RETURN(const std::unique_ptr<PickleGraph> graph,
                           ParsePickle(pickle));
  TRANSEG_ASSIGN_OR_RETURN(const PickleValue* dict,
                           SelectDict(graph->root(), options));

  CheckpointReader reader(zip, options.verify_crc);
  TensorMap tensors;
  for (const auto& [key, value] : dict->entries) {
    const PickleValue* call = TensorCall(value);
    if (call == nullptr || key->kind != Kind::kString) continue;
    absl::StatusOr<TensorRecord> record = ParseTensorCall(*call, prefix);
    absl::StatusOr<Tensor> tensor =
        record.ok() ? reader.Read(*record) : record.status();
    if (!tensor.ok()) {
      // Zip-level messages start with the path, which the caller adds
      // in front of the tensor's name instead.
      std::string message(tensor.status().message());
      const std::string path_prefix = absl::StrCat(zip.file().path(), ": ");
      if (message.starts_with(path_prefix)) {
        message = message.substr(path_prefix.size());
      }
      return absl::Status(
          tensor.status().code(),
          absl::StrCat("tensor \"", key->text, "\": ", message));
    }
    tensors[key->text] = *std::move(tensor);
  }
  if (tensors.empty()) {
    return absl::InvalidArgumentError("the selected dict holds no tensors");
  }
  return tensors;
}

}  // namespace

absl::StatusOr<TensorMap> ReadTorchCheckpoint(const std::filesystem::path& path,
                                              const TorchReadOptions& options) {
  char magic[2] = {0, 0};
  {
    TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> file,
                             RandomAccessFile::Open(path));
    if (file->size() >= 2) {
      TRANSEG_RETURN_IF_ERROR(file->ReadAt(0, 2, magic, "magic"));
    }
  }
  const bool zip_magic = magic[0] == 'P' && magic[1] == 'K';
  if (!zip_magic) {
    // The legacy format starts with a pickled magic number (protocol 2).
    if (static_cast<uint8_t>(magic[0]) == 0x80) {
      return absl::UnimplementedError(
          absl::StrCat(path.string(),
                       ": legacy (pre-1.6) torch.save format; re-save it "
                       "with torch.save(obj, f) from torch >= 1.6"));
    }
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": not a torch checkpoint (no ZIP magic)"));
  }
  absl::StatusOr<std::unique_ptr<ZipArchive>> zip = ZipArchive::Open(path);
  if (!zip.ok()) {
    // A file that starts like a ZIP but has no end record was cut short.
    if (absl::IsInvalidArgument(zip.status())) {
      return absl::DataLossError(zip.status().message());
    }
    return zip.status();
  }
  absl::StatusOr<TensorMap> tensors = ReadArchive(**zip, options);
  if (!tensors.ok()) return WithPath(tensors.status(), path.string());
  return tensors;
}

}  // namespace transeg::io
