#include "client/rpc/live_window.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace transeg::client {

LiveWindow::LiveWindow(const Options& options) : options_(options) {}

bool LiveWindow::HasRoom() const {
  return options_.max_in_flight <= 0 ||
         static_cast<int64_t>(in_flight_.size()) < options_.max_in_flight;
}

bool LiveWindow::ClosedOrHasRoom() const { return closed_ || HasRoom(); }

LiveWindow::Admission LiveWindow::Admit(int64_t index) {
  absl::MutexLock lock(&mu_);
  if (!options_.drop_when_full) {
    mu_.Await(absl::Condition(this, &LiveWindow::ClosedOrHasRoom));
  }
  if (closed_) return Admission::kClosed;
  if (!HasRoom()) {
    ++dropped_;
    return Admission::kDropped;
  }
  in_flight_.push_back({index, Clock::now()});
  ++admitted_;
  max_in_flight_seen_ =
      std::max(max_in_flight_seen_, static_cast<int64_t>(in_flight_.size()));
  return Admission::kSend;
}

absl::StatusOr<double> LiveWindow::Complete(int64_t index) {
  absl::MutexLock lock(&mu_);
  if (in_flight_.empty() || in_flight_.front().index != index) {
    return absl::FailedPreconditionError(absl::StrCat(
        "result for frame ", index, " where ",
        in_flight_.empty()
            ? std::string("no frame was in flight")
            : absl::StrCat("frame ", in_flight_.front().index, " was due")));
  }
  const double seconds = std::chrono::duration<double>(
                             Clock::now() - in_flight_.front().admitted_at)
                             .count();
  in_flight_.pop_front();
  return seconds;
}

void LiveWindow::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

int64_t LiveWindow::admitted() const {
  absl::MutexLock lock(&mu_);
  return admitted_;
}

int64_t LiveWindow::dropped() const {
  absl::MutexLock lock(&mu_);
  return dropped_;
}

int64_t LiveWindow::max_in_flight_seen() const {
  absl::MutexLock lock(&mu_);
  return max_in_flight_seen_;
}

}  // namespace transeg::client
