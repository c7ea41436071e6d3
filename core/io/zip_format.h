// File: core/io/zip_format.h
//
// The ZIP record signatures, fixed sizes and method numbers (PKWARE's
// APPNOTE.TXT, sections 4.3 and 4.4) that ZipArchive reads and ZipWriter
// writes. Internal to core/io.
#ifndef TRANSEG_CORE_IO_ZIP_FORMAT_H_
#define TRANSEG_CORE_IO_ZIP_FORMAT_H_

#include <cstddef>
#include <cstdint>

namespace transeg::io::zip {

inline constexpr uint32_t kLocalHeaderSignature = 0x04034b50;
inline constexpr uint32_t kCentralHeaderSignature = 0x02014b50;
inline constexpr uint32_t kEndSignature = 0x06054b50;
inline constexpr uint32_t kZip64EndSignature = 0x06064b50;
inline constexpr uint32_t kZip64LocatorSignature = 0x07064b50;
inline constexpr uint16_t kZip64ExtraId = 0x0001;
// Fixed parts of the records, before their variable-length fields.
inline constexpr size_t kLocalHeaderSize = 30;
inline constexpr size_t kCentralHeaderSize = 46;
inline constexpr size_t kEndSize = 22;
inline constexpr size_t kZip64LocatorSize = 20;
inline constexpr size_t kZip64EndSize = 56;
// A 32-bit size or offset at this value is saturated (ZIP64 holds it).
inline constexpr uint32_t kMax32 = 0xFFFFFFFFu;
// Compression methods.
inline constexpr uint16_t kStored = 0;
inline constexpr uint16_t kDeflated = 8;

}  // namespace transeg::io::zip

#endif  // TRANSEG_CORE_IO_ZIP_FORMAT_H_
