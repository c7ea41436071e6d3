// File: core/io/npy.h
//
// NumPy .npy arrays (format versions 1.0, 2.0 and 3.0), the exchange format of
// the CLI (../shared/docs/cli-contract.md: version 1.0, little-endian float32,
// C order). Layout and validation rules: docs/model-formats.md.
#ifndef TRANSEG_CORE_IO_NPY_H_
#define TRANSEG_CORE_IO_NPY_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/io/tensor.h"

namespace transeg::io {

// Parses a whole .npy file held in memory. Accepted element types: <f4 <f8
// <f2 <i8 <i4 <i2 |i1 |u1 |b1 ('=' and '<' both mean little-endian; '|' is
// for one-byte types). Fortran-order arrays are transposed to C order.
// On success `values` holds the elements in C order as float32 and
// `stored_dtype` the file's type.
// Errors: INVALID_ARGUMENT for a bad magic, a malformed header, a big-endian,
// structured or unsupported dtype; DATA_LOSS when the data is shorter or
// longer than the header's shape says.
absl::StatusOr<Tensor> ParseNpy(const std::string& bytes);

// Reads and parses `path`; messages name the file.
// Errors: those of ParseNpy, NOT_FOUND when the file does not exist.
absl::StatusOr<Tensor> ReadNpy(const std::filesystem::path& path);

// The bytes numpy (>= 1.23) writes for `np.save(f, a)` with `a` a C-order
// float32 array of `shape`: version 1.0, header padded with spaces so that
// data starts at a multiple of 64. `data` holds Product(shape) values.
// Errors: INVALID_ARGUMENT for a negative dimension or a header that does not
// fit version 1.0 (65535 bytes).
absl::StatusOr<std::string> EncodeNpy(const std::vector<int64_t>& shape,
                                      const float* data);

// EncodeNpy written to `path` (replaced if present).
// Errors: those of EncodeNpy; INTERNAL when the file cannot be written.
absl::Status WriteNpy(const std::filesystem::path& path,
                      const std::vector<int64_t>& shape, const float* data);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_NPY_H_
