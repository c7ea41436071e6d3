#include "core/store/store.h"

#include "absl/strings/str_cat.h"

namespace transeg::store {

absl::Status ValidateSequenceId(const std::string& id) {
  constexpr size_t kMaxLength = 128;
  if (id.empty()) return absl::InvalidArgumentError("sequence id is empty");
  if (id.size() > kMaxLength) {
    return absl::InvalidArgumentError(
        absl::StrCat("sequence id is ", id.size(),
                     " characters long, the limit is ", kMaxLength));
  }
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          "sequence id '", id, "' has a character outside [A-Za-z0-9._-]"));
    }
  }
  return absl::OkStatus();
}

const char* MaskKindName(MaskKind kind) {
  switch (kind) {
    case MaskKind::kAnnotation:
      return "annotation";
    case MaskKind::kGroundTruth:
      return "ground_truth";
    case MaskKind::kPrediction:
      return "prediction";
  }
  return "unknown";
}

std::vector<IndexRange> IndicesToRanges(
    const std::vector<int64_t>& sorted_indices) {
  std::vector<IndexRange> ranges;
  for (int64_t index : sorted_indices) {
    if (!ranges.empty() && ranges.back().end == index) {
      ranges.back().end = index + 1;
    } else {
      ranges.push_back({index, index + 1});
    }
  }
  return ranges;
}

}  // namespace transeg::store
