#include "core/store/blob_store.h"

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/util/sha256.h"

namespace transeg::store {

bool IsSha256Hex(std::string_view digest) {
  if (digest.size() != 64) return false;
  for (char c : digest) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

absl::StatusOr<std::string> VerifiedBlob(const std::string& digest,
                                         std::string bytes) {
  if (Sha256Hex(bytes) != digest) {
    return absl::DataLossError(absl::StrCat(
        "blob ", digest, " is corrupt: its content hashes differently"));
  }
  return bytes;
}

}  // namespace transeg::store
