#include "core/store/store.h"

#include <charconv>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"

namespace transeg::store {
namespace {

// The shortest text that reads back as `value`: two intrinsics that differ
// never print alike (absl::StrCat keeps only 6 digits).
std::string ShortestDouble(double value) {
  char buffer[32];
  const std::to_chars_result r =
      std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, r.ptr);
}

}  // namespace

absl::Status ValidateName(absl::string_view what, const std::string& id,
                          size_t max_length, absl::string_view punctuation) {
  if (id.empty())
    return absl::InvalidArgumentError(absl::StrCat(what, " is empty"));
  if (id.size() > max_length) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " is ", id.size(), " characters long, the limit is ",
                     max_length));
  }
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') ||
                    punctuation.find(c) != absl::string_view::npos;
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " '", id, "' has a character outside [A-Za-z0-9",
                       punctuation, "]"));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateSequenceId(const std::string& id) {
  return ValidateName("sequence id", id, 128, "._-");
}

absl::Status ValidateIntrinsics(const CameraIntrinsics& intrinsics) {
  const std::pair<const char*, double> values[] = {{"fx", intrinsics.fx},
                                                   {"fy", intrinsics.fy},
                                                   {"cx", intrinsics.cx},
                                                   {"cy", intrinsics.cy}};
  for (const auto& [name, value] : values) {
    if (!std::isfinite(value)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "intrinsics ", name, " = ", ShortestDouble(value), " is not finite"));
    }
  }
  // Back-projection divides by the focal lengths (X / Z = (x - cx) / fx):
  // zero or negative ones describe no pinhole camera.
  if (!(intrinsics.fx > 0) || !(intrinsics.fy > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("intrinsics focal lengths must be > 0, got ",
                     FormatIntrinsics(intrinsics)));
  }
  return absl::OkStatus();
}

std::string FormatIntrinsics(const CameraIntrinsics& intrinsics) {
  return absl::StrCat("fx=", ShortestDouble(intrinsics.fx),
                      " fy=", ShortestDouble(intrinsics.fy),
                      " cx=", ShortestDouble(intrinsics.cx),
                      " cy=", ShortestDouble(intrinsics.cy));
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

std::string FrameName(const std::string& sequence, int64_t index) {
  return absl::StrCat(sequence, "/", index);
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
