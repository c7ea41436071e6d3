#include "core/io/zip_writer.h"

#include <zlib.h>

#include <cerrno>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/io/zip_format.h"
#include "core/util/status_macros.h"

namespace transeg::io {
namespace {

// General purpose flag bit 11: the name is UTF-8 (set only for non-ASCII
// names, as Python's zipfile does).
constexpr uint16_t kUtf8Flag = 0x0800;
// MS-DOS date of 1980-01-01 ((year - 1980) << 9 | month << 5 | day), time 0.
constexpr uint16_t kDosDate = (1 << 5) | 1;
constexpr uint16_t kDosTime = 0;
// "Version made by": Unix (3) in the high byte, so unzip applies the mode
// in the external attributes; 2.0 is the version DEFLATE needs.
constexpr uint16_t kMadeBy = (3 << 8) | 20;
// -rw-r--r--, a regular file, in the external attributes' high half.
constexpr uint32_t kUnixRegularFile = 0100644u << 16;
constexpr size_t kMaxEntries = 0xFFFF;

void Put16(std::string* out, uint16_t v) {
  out->push_back(static_cast<char>(v & 0xFF));
  out->push_back(static_cast<char>(v >> 8));
}
void Put32(std::string* out, uint32_t v) {
  Put16(out, static_cast<uint16_t>(v & 0xFFFF));
  Put16(out, static_cast<uint16_t>(v >> 16));
}

// Raw DEFLATE (no zlib header, as ZIP method 8 holds it) of `bytes`.
absl::StatusOr<std::string> Deflate(std::string_view bytes) {
  z_stream z{};
  if (deflateInit2(&z, Z_DEFAULT_COMPRESSION, Z_DEFLATED, -MAX_WBITS, 8,
                   Z_DEFAULT_STRATEGY) != Z_OK) {
    return absl::InternalError("zlib deflateInit2 failed");
  }
  std::string out(deflateBound(&z, static_cast<uLong>(bytes.size())), '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
  z.avail_in = static_cast<uInt>(bytes.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  const int result = deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  if (result != Z_STREAM_END) {
    return absl::InternalError(
        absl::StrCat("zlib deflate failed (", result, ")"));
  }
  return out;
}

// INTERNAL "<what> <path>: <errno's reason>".
absl::Status ErrnoError(const char* what, const std::filesystem::path& path) {
  return absl::InternalError(
      absl::StrCat(what, " ", path.string(), ": ",
                   std::error_code(errno, std::generic_category()).message()));
}

bool IsAscii(const std::string& text) {
  for (const char c : text) {
    if (static_cast<unsigned char>(c) >= 0x80) return false;
  }
  return true;
}

}  // namespace

absl::StatusOr<std::unique_ptr<ZipWriter>> ZipWriter::Create(
    const std::filesystem::path& path) {
  std::filesystem::path partial = path;
  partial += ".partial";
  std::ofstream out(partial, std::ios::binary | std::ios::trunc);
  if (!out) {
    return ErrnoError("cannot create", partial);
  }
  return std::unique_ptr<ZipWriter>(
      new ZipWriter(path, std::move(partial), std::move(out)));
}

ZipWriter::~ZipWriter() {
  if (finished_) return;
  out_.close();
  std::error_code ignored;  // Best effort: the failure was already reported.
  std::filesystem::remove(partial_, ignored);
}

absl::Status ZipWriter::Write(std::string_view bytes) {
  out_.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out_) {
    return ErrnoError("cannot write", partial_);
  }
  offset_ += bytes.size();
  return absl::OkStatus();
}

absl::Status ZipWriter::Add(const std::string& name, std::string_view bytes) {
  if (finished_) {
    return absl::FailedPreconditionError(
        absl::StrCat(path_.string(), ": entry ", name, " added after Finish"));
  }
  if (name.empty() || name.front() == '/' || name.size() > 0xFFFF) {
    return absl::InvalidArgumentError(absl::StrCat(
        path_.string(), ": '", name, "' is no relative ZIP entry name"));
  }
  if (!names_.insert(name).second) {
    return absl::InvalidArgumentError(
        absl::StrCat(path_.string(), ": entry ", name, " added twice"));
  }
  if (names_.size() > kMaxEntries) {
    return absl::UnimplementedError(
        absl::StrCat(path_.string(), ": more than ", kMaxEntries,
                     " entries need ZIP64, which this writer does not write"));
  }
  const auto past_4gib = [&] {
    return absl::UnimplementedError(absl::StrCat(
        path_.string(), ": entry ", name,
        " passes 4 GiB, which needs ZIP64; this writer does not write it"));
  };
  if (bytes.size() > zip::kMax32) return past_4gib();
  TRANSEG_ASSIGN_OR_RETURN(std::string deflated, Deflate(bytes));
  const bool deflate = deflated.size() < bytes.size();
  const std::string_view data = deflate ? std::string_view(deflated) : bytes;
  if (offset_ > zip::kMax32 || data.size() > zip::kMax32 - offset_)
    return past_4gib();
  const uint32_t crc = static_cast<uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(bytes.data()),
            static_cast<uInt>(bytes.size())));
  const uint16_t method = deflate ? zip::kDeflated : zip::kStored;
  const uint16_t flags = IsAscii(name) ? 0 : kUtf8Flag;
  const uint16_t needed = deflate ? 20 : 10;
  const auto common = [&](std::string* out) {
    Put16(out, needed);
    Put16(out, flags);
    Put16(out, method);
    Put16(out, kDosTime);
    Put16(out, kDosDate);
    Put32(out, crc);
    Put32(out, static_cast<uint32_t>(data.size()));
    Put32(out, static_cast<uint32_t>(bytes.size()));
    Put16(out, static_cast<uint16_t>(name.size()));
    Put16(out, 0);  // Extra field length.
  };
  std::string local;
  Put32(&local, zip::kLocalHeaderSignature);
  common(&local);
  local += name;

  Put32(&directory_, zip::kCentralHeaderSignature);
  Put16(&directory_, kMadeBy);
  common(&directory_);
  Put16(&directory_, 0);  // Comment length.
  Put16(&directory_, 0);  // Disk number.
  Put16(&directory_, 0);  // Internal attributes.
  Put32(&directory_, kUnixRegularFile);
  Put32(&directory_, static_cast<uint32_t>(offset_));
  directory_ += name;

  TRANSEG_RETURN_IF_ERROR(Write(local));
  return Write(data);
}

absl::Status ZipWriter::Finish() {
  if (finished_) {
    return absl::FailedPreconditionError(
        absl::StrCat(path_.string(), ": Finish called twice"));
  }
  const uint64_t directory_offset = offset_;
  if (directory_offset + directory_.size() > zip::kMax32) {
    return absl::UnimplementedError(
        absl::StrCat(path_.string(),
                     ": the archive passes 4 GiB, which needs ZIP64; this "
                     "writer does not write it"));
  }
  std::string end;
  Put32(&end, zip::kEndSignature);
  Put16(&end, 0);  // This disk.
  Put16(&end, 0);  // The directory's disk.
  Put16(&end, static_cast<uint16_t>(names_.size()));
  Put16(&end, static_cast<uint16_t>(names_.size()));
  Put32(&end, static_cast<uint32_t>(directory_.size()));
  Put32(&end, static_cast<uint32_t>(directory_offset));
  Put16(&end, 0);  // Comment length.
  TRANSEG_RETURN_IF_ERROR(Write(directory_));
  TRANSEG_RETURN_IF_ERROR(Write(end));
  out_.close();
  if (!out_) {
    return ErrnoError("cannot write", partial_);
  }
  std::error_code error;
  std::filesystem::rename(partial_, path_, error);
  if (error) {
    return absl::InternalError(absl::StrCat("cannot rename ", partial_.string(),
                                            " to ", path_.string(), ": ",
                                            error.message()));
  }
  finished_ = true;
  return absl::OkStatus();
}

}  // namespace transeg::io
