// File: core/util/sha256.h
//
// SHA-256 digests, the content addresses of stored frames and masks.
#ifndef TRANSEG_CORE_UTIL_SHA256_H_
#define TRANSEG_CORE_UTIL_SHA256_H_

#include <string>
#include <string_view>

namespace transeg {

// Lowercase hex SHA-256 of `bytes` (64 characters).
std::string Sha256Hex(std::string_view bytes);

}  // namespace transeg

#endif  // TRANSEG_CORE_UTIL_SHA256_H_
