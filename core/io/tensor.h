// File: core/io/tensor.h
//
// The in-memory form of a named weight tensor, as every weight-file reader in
// core/io (safetensors, torch .pth, .npy) produces it and every model loader
// (core/vit, core/sde) consumes it. Readers convert the stored element type to
// float32 and record the original dtype so loaders can reject what they do not
// accept.
#ifndef TRANSEG_CORE_IO_TENSOR_H_
#define TRANSEG_CORE_IO_TENSOR_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace transeg::io {

// Element type as stored in the file (before conversion to float32).
enum class DType { kF32, kF16, kBF16, kF64, kI64, kI32, kI16, kI8, kU8, kBool };

struct Tensor {
  // Type of the elements in the file; `values` always holds float32.
  DType stored_dtype = DType::kF32;
  // Dimensions, outermost first (C order), as in the file.
  std::vector<int64_t> shape;
  // Product(shape) values in C order.
  std::vector<float> values;

  int64_t NumElements() const {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    return n;
  }
};

// Tensors by their name in the file (e.g. "blocks.0.attn.qkv.weight").
using TensorMap = std::map<std::string, Tensor>;

}  // namespace transeg::io

#endif  // TRANSEG_CORE_IO_TENSOR_H_
