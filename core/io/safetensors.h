// File: core/io/safetensors.h
//
// The safetensors weight format (Hugging Face): an 8-byte little-endian header
// length N, N bytes of JSON ({name: {dtype, shape, data_offsets}} plus an
// optional "__metadata__" of strings), then the tensors' bytes. Layout and
// validation rules: docs/model-formats.md.
#ifndef TRANSEG_CORE_IO_SAFETENSORS_H_
#define TRANSEG_CORE_IO_SAFETENSORS_H_

#include <filesystem>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/tensor.h"

namespace transeg::io {

// Reads every tensor of `path`, converted to float32 (dtypes F64 F32 F16 BF16
// I64 I32 I16 I8 U8 BOOL; `stored_dtype` records which). Each tensor is
// fetched with one read. The whole file is validated before any data is read:
// the header must be valid JSON, every tensor must have a known dtype, a shape
// of non-negative integers and data_offsets [begin, end] with end - begin ==
// numel * dtype size, and the tensors must tile the data buffer exactly (no
// overlap, no gap, nothing left over), as the reference implementation
// demands.
// Errors (messages name the file and the tensor): NOT_FOUND for a missing
// file; DATA_LOSS when the header length or an offset points past the file or
// a tensor's byte range disagrees with its shape; INVALID_ARGUMENT for
// malformed JSON, a missing/ill-typed field, an unsupported dtype, overlapping
// or gapped offsets.
absl::StatusOr<TensorMap> ReadSafetensors(const std::filesystem::path& path);

// Writes `tensors` as F32 safetensors (names in map order, contiguous data,
// header padded with spaces to a multiple of 8 bytes as the reference writer
// does). `stored_dtype` is ignored: the float values are what is written.
// Errors: INVALID_ARGUMENT when a tensor's values disagree with its shape or
// a name is "__metadata__"; INTERNAL when the file cannot be written.
absl::Status WriteSafetensors(const std::filesystem::path& path,
                              const TensorMap& tensors);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_SAFETENSORS_H_
