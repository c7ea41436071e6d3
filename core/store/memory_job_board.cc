// NewMemoryJobBoard (job_board.h): the jobs of one process, under one mutex;
// a condition variable wakes AwaitChange instead of polling.
#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "core/store/job_board.h"

namespace transeg::store {
namespace {

class MemoryJobBoard final : public JobBoard {
 public:
  absl::Status Submit(const std::string& id, const std::string& kind,
                      const std::string& request) override {
    if (absl::Status s = ValidateJobId(id); !s.ok()) return s;
    if (kind.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("job ", id, ": kind is empty"));
    }
    absl::MutexLock lock(&mu_);
    if (jobs_.contains(id)) {
      return absl::AlreadyExistsError(absl::StrCat("job ", id, " exists"));
    }
    Job& job = jobs_[id];
    job.record.id = id;
    job.record.kind = kind;
    job.record.request = request;
    job.record.created_ns = job.record.updated_ns = absl::GetCurrentTimeNanos();
    job.order = next_order_++;
    changed_.SignalAll();
    return absl::OkStatus();
  }

  absl::StatusOr<std::optional<JobRecord>> ClaimNext(
      const std::string& owner, const std::vector<std::string>& kinds,
      absl::Duration lease) override {
    absl::MutexLock lock(&mu_);
    const int64_t now = absl::GetCurrentTimeNanos();
    Job* oldest = nullptr;
    for (auto& [id, job] : jobs_) {
      const JobRecord& r = job.record;
      const bool claimable =
          r.state == JobState::kQueued ||
          (r.state == JobState::kRunning && r.lease_expiry_ns <= now);
      if (!claimable ||
          std::find(kinds.begin(), kinds.end(), r.kind) == kinds.end()) {
        continue;
      }
      if (oldest == nullptr || job.order < oldest->order) oldest = &job;
    }
    if (oldest == nullptr) return std::nullopt;
    JobRecord& r = oldest->record;
    r.state = JobState::kRunning;
    r.owner = owner;
    r.attempts++;
    r.lease_expiry_ns = now + absl::ToInt64Nanoseconds(lease);
    r.updated_ns = now;
    changed_.SignalAll();
    return r;
  }

  absl::Status Renew(const std::string& id, const std::string& owner,
                     absl::Duration lease) override {
    absl::MutexLock lock(&mu_);
    absl::StatusOr<Job*> job = Held(id, owner);
    if (!job.ok()) return job.status();
    (*job)->record.lease_expiry_ns =
        absl::GetCurrentTimeNanos() + absl::ToInt64Nanoseconds(lease);
    return absl::OkStatus();
  }

  absl::Status AppendEvent(const std::string& id, const std::string& owner,
                           int64_t seq, const std::string& payload) override {
    absl::MutexLock lock(&mu_);
    absl::StatusOr<Job*> job = Held(id, owner);
    if (!job.ok()) return job.status();
    std::vector<std::string>& events = (*job)->events;
    const int64_t count = static_cast<int64_t>(events.size());
    if (seq < 0 || seq > count) {
      return absl::InvalidArgumentError(absl::StrCat(
          "job ", id, ": event ", seq, " would leave a gap after ", count));
    }
    if (seq == count) {
      events.push_back(payload);
      (*job)->record.event_count = count + 1;
      (*job)->record.updated_ns = absl::GetCurrentTimeNanos();
      changed_.SignalAll();
    }
    return absl::OkStatus();
  }

  absl::Status Finish(const std::string& id, const std::string& owner,
                      const absl::Status& status) override {
    absl::MutexLock lock(&mu_);
    absl::StatusOr<Job*> job = Held(id, owner, /*cancel_is_error=*/false);
    if (!job.ok()) return job.status();
    JobRecord& r = (*job)->record;
    r.state = status.ok() ? JobState::kSucceeded
              : status.code() == absl::StatusCode::kCancelled
                  ? JobState::kCancelled
                  : JobState::kFailed;
    r.status = status;
    r.lease_expiry_ns = 0;
    r.updated_ns = absl::GetCurrentTimeNanos();
    changed_.SignalAll();
    return absl::OkStatus();
  }

  absl::Status Cancel(const std::string& id) override {
    absl::MutexLock lock(&mu_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return UnknownJob(id);
    JobRecord& r = it->second.record;
    if (IsFinished(r.state)) return absl::OkStatus();
    r.updated_ns = absl::GetCurrentTimeNanos();
    if (r.state == JobState::kQueued) {
      r.state = JobState::kCancelled;
      r.status = absl::CancelledError(absl::StrCat("job ", id, " cancelled"));
    } else {
      r.cancel_requested = true;
    }
    changed_.SignalAll();
    return absl::OkStatus();
  }

  absl::StatusOr<JobRecord> GetJob(const std::string& id) const override {
    absl::MutexLock lock(&mu_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return UnknownJob(id);
    return it->second.record;
  }

  absl::StatusOr<std::vector<JobEvent>> ListEvents(const std::string& id,
                                                   int64_t from,
                                                   int limit) const override {
    absl::MutexLock lock(&mu_);
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return UnknownJob(id);
    const std::vector<std::string>& events = it->second.events;
    std::vector<JobEvent> out;
    for (int64_t seq = std::max<int64_t>(from, 0);
         seq < static_cast<int64_t>(events.size()) &&
         static_cast<int>(out.size()) < limit;
         ++seq) {
      out.push_back({seq, events[seq]});
    }
    return out;
  }

  absl::StatusOr<JobRecord> AwaitChange(const std::string& id,
                                        int64_t known_events,
                                        absl::Duration timeout) const override {
    const absl::Time deadline = absl::Now() + timeout;
    absl::MutexLock lock(&mu_);
    while (true) {
      auto it = jobs_.find(id);
      if (it == jobs_.end()) return UnknownJob(id);
      const JobRecord& r = it->second.record;
      if (r.event_count > known_events || IsFinished(r.state)) return r;
      if (changed_.WaitWithDeadline(&mu_, deadline)) return r;
    }
  }

  absl::StatusOr<int64_t> PurgeFinished(absl::Time before) override {
    absl::MutexLock lock(&mu_);
    const int64_t limit = absl::ToUnixNanos(before);
    return static_cast<int64_t>(std::erase_if(jobs_, [limit](const auto& kv) {
      const JobRecord& r = kv.second.record;
      return IsFinished(r.state) && r.updated_ns < limit;
    }));
  }

 private:
  struct Job {
    JobRecord record;
    std::vector<std::string> events;
    int64_t order = 0;  // Submission order: ClaimNext takes the oldest.
  };

  static absl::Status UnknownJob(const std::string& id) {
    return absl::NotFoundError(absl::StrCat("unknown job ", id));
  }

  // The running job `id` that `owner` holds, or the error Renew /
  // AppendEvent / Finish answer. An expired lease that nobody claimed yet
  // is still held: only a claim by another runner takes a job away.
  absl::StatusOr<Job*> Held(const std::string& id, const std::string& owner,
                            bool cancel_is_error = true)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    auto it = jobs_.find(id);
    if (it == jobs_.end()) return UnknownJob(id);
    const JobRecord& r = it->second.record;
    if (r.state != JobState::kRunning || r.owner != owner) {
      return absl::FailedPreconditionError(
          absl::StrCat("job ", id, " is not held by '", owner, "' (",
                       JobStateName(r.state), ", owner '", r.owner, "')"));
    }
    if (cancel_is_error && r.cancel_requested) {
      return absl::CancelledError(absl::StrCat("job ", id, " was cancelled"));
    }
    return &it->second;
  }

  mutable absl::Mutex mu_;
  mutable absl::CondVar changed_;
  std::map<std::string, Job> jobs_ ABSL_GUARDED_BY(mu_);
  int64_t next_order_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace

std::unique_ptr<JobBoard> NewMemoryJobBoard() {
  return std::make_unique<MemoryJobBoard>();
}

}  // namespace transeg::store
