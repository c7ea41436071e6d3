#include "core/io/dtype.h"

#include <bit>
#include <cstring>

namespace transeg::io {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the readers copy little-endian file bytes as host values");

// IEEE 754 binary16 -> binary32, exact for every input (subnormals, inf,
// NaN payload kept in the high mantissa bits).
float HalfToFloat(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16;
  const uint32_t exponent = (h >> 10) & 0x1Fu;
  uint32_t mantissa = h & 0x3FFu;
  uint32_t bits;
  if (exponent == 0x1F) {
    bits = sign | 0x7F800000u | (mantissa << 13);
  } else if (exponent != 0) {
    bits = sign | ((exponent + 112) << 23) | (mantissa << 13);
  } else if (mantissa == 0) {
    bits = sign;
  } else {
    // Subnormal half: normalise, 2^-14 * (m / 1024).
    int e = -1;
    do {
      ++e;
      mantissa <<= 1;
    } while ((mantissa & 0x400u) == 0);
    bits = sign | (static_cast<uint32_t>(112 - e) << 23) |
           ((mantissa & 0x3FFu) << 13);
  }
  return std::bit_cast<float>(bits);
}

template <typename T>
void Convert(const void* src, int64_t count, float* dst) {
  const char* bytes = static_cast<const char*>(src);
  for (int64_t i = 0; i < count; ++i) {
    T value;
    std::memcpy(&value, bytes + i * sizeof(T), sizeof(T));
    dst[i] = static_cast<float>(value);
  }
}

}  // namespace

size_t DTypeSize(DType dtype) {
  switch (dtype) {
    case DType::kF64:
    case DType::kI64:
      return 8;
    case DType::kF32:
    case DType::kI32:
      return 4;
    case DType::kF16:
    case DType::kBF16:
    case DType::kI16:
      return 2;
    case DType::kI8:
    case DType::kU8:
    case DType::kBool:
      return 1;
  }
  return 1;
}

const char* DTypeName(DType dtype) {
  switch (dtype) {
    case DType::kF32:
      return "float32";
    case DType::kF16:
      return "float16";
    case DType::kBF16:
      return "bfloat16";
    case DType::kF64:
      return "float64";
    case DType::kI64:
      return "int64";
    case DType::kI32:
      return "int32";
    case DType::kI16:
      return "int16";
    case DType::kI8:
      return "int8";
    case DType::kU8:
      return "uint8";
    case DType::kBool:
      return "bool";
  }
  return "unknown";
}

void DecodeToFloat(DType dtype, const void* src, int64_t count, float* dst) {
  if (count <= 0) return;  // src/dst may be null for empty tensors
  const char* bytes = static_cast<const char*>(src);
  switch (dtype) {
    case DType::kF32:
      std::memcpy(dst, src, static_cast<size_t>(count) * sizeof(float));
      return;
    case DType::kF64:
      return Convert<double>(src, count, dst);
    case DType::kI64:
      return Convert<int64_t>(src, count, dst);
    case DType::kI32:
      return Convert<int32_t>(src, count, dst);
    case DType::kI16:
      return Convert<int16_t>(src, count, dst);
    case DType::kI8:
      return Convert<int8_t>(src, count, dst);
    case DType::kU8:
      return Convert<uint8_t>(src, count, dst);
    case DType::kBool:
      for (int64_t i = 0; i < count; ++i) dst[i] = bytes[i] != 0 ? 1.0f : 0.0f;
      return;
    case DType::kF16:
      for (int64_t i = 0; i < count; ++i) {
        uint16_t h;
        std::memcpy(&h, bytes + 2 * i, 2);
        dst[i] = HalfToFloat(h);
      }
      return;
    case DType::kBF16:
      // bfloat16 is the high half of a float32: widening is exact.
      for (int64_t i = 0; i < count; ++i) {
        uint16_t h;
        std::memcpy(&h, bytes + 2 * i, 2);
        dst[i] = std::bit_cast<float>(static_cast<uint32_t>(h) << 16);
      }
      return;
  }
}

}  // namespace transeg::io
