#include "core/io/zip_archive.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/io/zip_format.h"
#include "core/util/status_macros.h"

namespace transeg::io {
namespace {

// DEFLATE expands at most about 1032:1 (a 258-byte match per 2 bits).
constexpr uint64_t kMaxDeflateRatio = 1032;

// Little-endian field reads from a bounds-checked buffer.
uint16_t U16(std::string_view b, size_t at) {
  return static_cast<uint16_t>(static_cast<uint8_t>(b[at]) |
                               (static_cast<uint8_t>(b[at + 1]) << 8));
}
uint32_t U32(std::string_view b, size_t at) {
  return static_cast<uint32_t>(U16(b, at)) |
         (static_cast<uint32_t>(U16(b, at + 2)) << 16);
}
uint64_t U64(std::string_view b, size_t at) {
  return static_cast<uint64_t>(U32(b, at)) |
         (static_cast<uint64_t>(U32(b, at + 4)) << 32);
}

uint32_t Crc32(const void* data, uint64_t length) {
  uLong crc = crc32(0L, Z_NULL, 0);
  const Bytef* bytes = static_cast<const Bytef*>(data);
  while (length > 0) {
    const uInt chunk =
        static_cast<uInt>(std::min<uint64_t>(length, uint64_t{1} << 30));
    crc = crc32(crc, bytes, chunk);
    bytes += chunk;
    length -= chunk;
  }
  return static_cast<uint32_t>(crc);
}

// DATA_LOSS unless the entry's `entry.size` bytes at `data` have its CRC-32.
absl::Status CheckCrc(const std::string& path, const std::string& name,
                      const ZipArchive::Entry& entry, const void* data) {
  if (Crc32(data, entry.size) == entry.crc32) return absl::OkStatus();
  return absl::DataLossError(absl::StrCat(path, ": entry ", name,
                                          " fails its CRC-32 check (corrupt)"));
}

}  // namespace

absl::StatusOr<std::unique_ptr<ZipArchive>> ZipArchive::Open(
    const std::filesystem::path& path) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> file,
                           RandomAccessFile::Open(path));
  std::unique_ptr<ZipArchive> archive(new ZipArchive(std::move(file)));
  TRANSEG_RETURN_IF_ERROR(archive->ParseCentralDirectory());
  return archive;
}

absl::Status ZipArchive::ParseCentralDirectory() {
  const std::string& path = file_->path();
  const uint64_t file_size = file_->size();
  if (file_size < zip::kEndSize) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a ZIP archive (", file_size, " bytes)"));
  }
  // The end record sits in the last 22 + 65535 (maximum comment) bytes.
  const uint64_t tail_size =
      std::min<uint64_t>(file_size, zip::kEndSize + 0xFFFF);
  const uint64_t tail_start = file_size - tail_size;
  TRANSEG_ASSIGN_OR_RETURN(
      const std::string tail,
      file_->ReadString(tail_start, tail_size, "ZIP end record"));
  size_t end_at = std::string_view::npos;
  for (size_t at = tail.size() - zip::kEndSize + 1; at-- > 0;) {
    if (U32(tail, at) == zip::kEndSignature &&
        at + zip::kEndSize + U16(tail, at + 20) == tail.size()) {
      end_at = at;
      break;
    }
  }
  if (end_at == std::string_view::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat(path,
                     ": not a ZIP archive (no end-of-central-directory record; "
                     "truncated?)"));
  }
  if (U16(tail, end_at + 4) != 0 || U16(tail, end_at + 6) != 0) {
    return absl::UnimplementedError(
        absl::StrCat(path, ": multi-disk ZIP archives are not supported"));
  }
  uint64_t count = U16(tail, end_at + 10);
  uint64_t directory_size = U32(tail, end_at + 12);
  uint64_t directory_offset = U32(tail, end_at + 16);
  uint64_t directory_limit = tail_start + end_at;  // the directory ends here

  // A ZIP64 locator directly before the end record points at the ZIP64 end
  // record, whose 64-bit fields replace the saturated 16/32-bit ones.
  if (end_at >= zip::kZip64LocatorSize &&
      U32(tail, end_at - zip::kZip64LocatorSize) ==
          zip::kZip64LocatorSignature) {
    const uint64_t zip64_end_offset =
        U64(tail, end_at - zip::kZip64LocatorSize + 8);
    TRANSEG_ASSIGN_OR_RETURN(
        const std::string record,
        file_->ReadString(zip64_end_offset, zip::kZip64EndSize,
                          "ZIP64 end-of-central-directory record"));
    if (U32(record, 0) != zip::kZip64EndSignature) {
      return absl::DataLossError(
          absl::StrCat(path, ": bad ZIP64 end-of-central-directory record"));
    }
    count = U64(record, 32);
    directory_size = U64(record, 40);
    directory_offset = U64(record, 48);
    directory_limit = zip64_end_offset;
  }
  if (directory_offset > directory_limit ||
      directory_size > directory_limit - directory_offset) {
    return absl::DataLossError(absl::StrCat(
        path, ": central directory [", directory_offset, ", +", directory_size,
        ") lies outside the archive (truncated?)"));
  }
  TRANSEG_ASSIGN_OR_RETURN(
      const std::string directory,
      file_->ReadString(directory_offset, directory_size, "central directory"));

  size_t at = 0;
  for (uint64_t i = 0; i < count; ++i) {
    if (directory.size() - at < zip::kCentralHeaderSize ||
        U32(directory, at) != zip::kCentralHeaderSignature) {
      return absl::DataLossError(
          absl::StrCat(path, ": central directory entry ", i, " of ", count,
                       " is malformed or truncated"));
    }
    const uint16_t flags = U16(directory, at + 8);
    Entry entry;
    entry.method = U16(directory, at + 10);
    entry.crc32 = U32(directory, at + 16);
    entry.compressed_size = U32(directory, at + 20);
    entry.size = U32(directory, at + 24);
    const size_t name_len = U16(directory, at + 28);
    const size_t extra_len = U16(directory, at + 30);
    const size_t comment_len = U16(directory, at + 32);
    entry.local_header_offset = U32(directory, at + 42);
    if (directory.size() - at - zip::kCentralHeaderSize <
        name_len + extra_len + comment_len) {
      return absl::DataLossError(absl::StrCat(
          path, ": central directory entry ", i, " runs past the directory"));
    }
    std::string name = directory.substr(at + zip::kCentralHeaderSize, name_len);
    if (flags & 0x1) {
      return absl::UnimplementedError(
          absl::StrCat(path, ": entry ", name, " is encrypted"));
    }
    // ZIP64 extra field: 8-byte values for exactly the fields saturated at
    // 0xFFFFFFFF, in the order size, compressed size, local header offset.
    const std::string_view extra = std::string_view(directory).substr(
        at + zip::kCentralHeaderSize + name_len, extra_len);
    for (size_t e = 0; e + 4 <= extra.size();) {
      const uint16_t id = U16(extra, e);
      const size_t len = U16(extra, e + 2);
      if (e + 4 + len > extra.size()) break;
      if (id == zip::kZip64ExtraId) {
        size_t field = e + 4;
        uint64_t* saturated[] = {&entry.size, &entry.compressed_size,
                                 &entry.local_header_offset};
        for (uint64_t* value : saturated) {
          if (*value != zip::kMax32) continue;
          if (field + 8 > e + 4 + len) {
            return absl::DataLossError(absl::StrCat(
                path, ": entry ", name, ": ZIP64 extra field too short"));
          }
          *value = U64(extra, field);
          field += 8;
        }
      }
      e += 4 + len;
    }
    at += zip::kCentralHeaderSize + name_len + extra_len + comment_len;
    entries_[std::move(name)] = entry;
  }
  return absl::OkStatus();
}

absl::StatusOr<uint64_t> ZipArchive::LocalDataOffset(
    const std::string& name) const {
  const auto it = entries_.find(name);
  if (it == entries_.end()) {
    return absl::NotFoundError(
        absl::StrCat(file_->path(), ": no entry ", name, " in the archive"));
  }
  const Entry& entry = it->second;
  char header[zip::kLocalHeaderSize];
  TRANSEG_RETURN_IF_ERROR(
      file_->ReadAt(entry.local_header_offset, zip::kLocalHeaderSize, header,
                    absl::StrCat("local header of ", name)));
  const std::string_view local(header, zip::kLocalHeaderSize);
  if (U32(local, 0) != zip::kLocalHeaderSignature) {
    return absl::DataLossError(
        absl::StrCat(file_->path(), ": bad local header for entry ", name));
  }
  // The local extra field (torch pads it to align data to 64 bytes) may
  // differ from the central one, so the data offset comes from here.
  const uint64_t data_offset = entry.local_header_offset +
                               zip::kLocalHeaderSize + U16(local, 26) +
                               U16(local, 28);
  const uint64_t data_size =
      entry.method == zip::kStored ? entry.size : entry.compressed_size;
  if (data_offset > file_->size() || data_size > file_->size() - data_offset) {
    return absl::DataLossError(
        absl::StrCat(file_->path(), ": entry ", name, " (", data_size,
                     " bytes) runs past the end of the file (truncated?)"));
  }
  return data_offset;
}

absl::StatusOr<uint64_t> ZipArchive::DataOffset(const std::string& name) const {
  TRANSEG_ASSIGN_OR_RETURN(const uint64_t data_offset, LocalDataOffset(name));
  const Entry& entry = entries_.at(name);
  if (entry.method != zip::kStored) {
    return absl::UnimplementedError(absl::StrCat(
        file_->path(), ": entry ", name, " is compressed (method ",
        entry.method,
        "); only stored entries are supported, as torch.save writes them"));
  }
  return data_offset;
}

absl::Status ZipArchive::ReadRange(const std::string& name, uint64_t offset,
                                   uint64_t length, void* dst) const {
  TRANSEG_ASSIGN_OR_RETURN(const uint64_t data_offset, DataOffset(name));
  const Entry& entry = entries_.at(name);
  if (offset > entry.size || length > entry.size - offset) {
    return absl::OutOfRangeError(
        absl::StrCat(file_->path(), ": bytes [", offset, ", ", offset + length,
                     ") are outside entry ", name, " (", entry.size, ")"));
  }
  return file_->ReadAt(data_offset + offset, length, dst,
                       absl::StrCat("entry ", name));
}

absl::Status ZipArchive::ReadEntry(const std::string& name, void* dst,
                                   bool verify_crc) const {
  TRANSEG_ASSIGN_OR_RETURN(const uint64_t data_offset, DataOffset(name));
  const Entry& entry = entries_.at(name);
  TRANSEG_RETURN_IF_ERROR(file_->ReadAt(data_offset, entry.size, dst,
                                        absl::StrCat("entry ", name)));
  return verify_crc ? CheckCrc(file_->path(), name, entry, dst)
                    : absl::OkStatus();
}

absl::StatusOr<std::string> ZipArchive::ReadEntryString(
    const std::string& name) const {
  TRANSEG_ASSIGN_OR_RETURN(const uint64_t data_offset, LocalDataOffset(name));
  const Entry& entry = entries_.at(name);
  if (entry.method == zip::kStored) {
    std::string bytes(entry.size, '\0');
    TRANSEG_RETURN_IF_ERROR(ReadEntry(name, bytes.data(), /*verify_crc=*/true));
    return bytes;
  }
  if (entry.method != zip::kDeflated) {
    return absl::UnimplementedError(absl::StrCat(
        file_->path(), ": entry ", name, " uses method ", entry.method,
        "; only stored (0) and deflated (8) are "
        "supported"));
  }
  // DEFLATE expands at most about 1032:1, so a larger claimed size is a
  // corrupt (or hostile) directory, refused before allocating it.
  if (entry.size > zip::kMax32 ||
      entry.size > (entry.compressed_size + 1) * kMaxDeflateRatio) {
    return absl::DataLossError(absl::StrCat(
        file_->path(), ": entry ", name, " claims ", entry.size, " bytes from ",
        entry.compressed_size, " compressed (corrupt)"));
  }
  TRANSEG_ASSIGN_OR_RETURN(std::string compressed,
                           file_->ReadString(data_offset, entry.compressed_size,
                                             absl::StrCat("entry ", name)));
  std::string bytes(entry.size, '\0');
  z_stream z{};
  if (inflateInit2(&z, -MAX_WBITS) != Z_OK) {
    return absl::InternalError("zlib inflateInit2 failed");
  }
  z.next_in = reinterpret_cast<Bytef*>(compressed.data());
  z.avail_in = static_cast<uInt>(compressed.size());
  z.next_out = reinterpret_cast<Bytef*>(bytes.data());
  z.avail_out = static_cast<uInt>(bytes.size());
  const int result = inflate(&z, Z_FINISH);
  const uint64_t inflated = z.total_out;
  inflateEnd(&z);
  if (result != Z_STREAM_END || inflated != entry.size) {
    return absl::DataLossError(absl::StrCat(file_->path(), ": entry ", name,
                                            " does not inflate to its ",
                                            entry.size, " bytes (corrupt)"));
  }
  TRANSEG_RETURN_IF_ERROR(CheckCrc(file_->path(), name, entry, bytes.data()));
  return bytes;
}

}  // namespace transeg::io
