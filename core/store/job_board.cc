#include "core/store/job_board.h"

#include "absl/strings/str_cat.h"

namespace transeg::store {

const char* JobStateName(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "queued";
    case JobState::kRunning:
      return "running";
    case JobState::kSucceeded:
      return "succeeded";
    case JobState::kFailed:
      return "failed";
    case JobState::kCancelled:
      return "cancelled";
  }
  return "unknown";
}

bool IsFinished(JobState state) {
  return state == JobState::kSucceeded || state == JobState::kFailed ||
         state == JobState::kCancelled;
}

absl::Status ValidateJobId(const std::string& id) {
  constexpr size_t kMaxLength = 64;
  if (id.empty()) return absl::InvalidArgumentError("job id is empty");
  if (id.size() > kMaxLength) {
    return absl::InvalidArgumentError(
        absl::StrCat("job id is ", id.size(), " characters long, the limit is ",
                     kMaxLength));
  }
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                    (c >= '0' && c <= '9') || c == '_' || c == '-';
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          "job id '", id, "' has a character outside [A-Za-z0-9_-]"));
    }
  }
  return absl::OkStatus();
}

}  // namespace transeg::store
