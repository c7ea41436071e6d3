#include "server/ops/call_limit.h"

#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace transeg::server {

CallLimit::CallLimit(std::string calls, std::string option, int limit)
    : calls_(std::move(calls)), option_(std::move(option)), limit_(limit) {}

CallLimit::Slot::Slot(Slot&& other) noexcept
    : limit_(std::exchange(other.limit_, nullptr)) {}

CallLimit::Slot& CallLimit::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    Reset();
    limit_ = std::exchange(other.limit_, nullptr);
  }
  return *this;
}

CallLimit::Slot::~Slot() { Reset(); }

void CallLimit::Slot::Reset() {
  if (limit_ != nullptr) std::exchange(limit_, nullptr)->Release();
}

absl::StatusOr<CallLimit::Slot> CallLimit::Acquire() {
  absl::MutexLock lock(&mu_);
  if (limit_ > 0 && in_use_ >= limit_) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the server is running ", in_use_, " ", calls_,
                     ", as many as it takes at once (", option_, " ", limit_,
                     "); retry when one has finished"));
  }
  ++in_use_;
  return Slot(this);
}

int CallLimit::in_use() const {
  absl::MutexLock lock(&mu_);
  return in_use_;
}

void CallLimit::Release() {
  absl::MutexLock lock(&mu_);
  --in_use_;
}

}  // namespace transeg::server
