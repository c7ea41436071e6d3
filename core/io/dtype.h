// File: core/io/dtype.h
//
// Element types of weight files (io::DType, declared in tensor.h): their size,
// their name, and their decoding to float32. Every reader in core/io (npy,
// safetensors, torch .pth) converts through DecodeToFloat so each format
// gets the same rounding.
#ifndef TRANSEG_CORE_IO_DTYPE_H_
#define TRANSEG_CORE_IO_DTYPE_H_

#include <cstddef>
#include <cstdint>

#include "core/io/tensor.h"

namespace transeg::io {

// Bytes per element of `dtype` as stored (kBool: 1).
size_t DTypeSize(DType dtype);

// Short lowercase name ("float32", "bfloat16", "int64", "bool", ...).
const char* DTypeName(DType dtype);

// Converts `count` little-endian elements of `dtype` starting at `src` (any
// alignment) to float32 at `dst`. Integers wider than 24 bits round to the
// nearest float; bool is 0 or 1 (any nonzero byte counts as true).
// Thread-safe; no allocation.
void DecodeToFloat(DType dtype, const void* src, int64_t count, float* dst);

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_DTYPE_H_
