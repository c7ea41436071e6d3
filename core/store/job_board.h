// File: core/store/job_board.h
//
// The JobBoard records long-running work (a propagation, a selection round)
// as jobs that any replica of the server may run and any replica may follow.
// A job is submitted once, claimed by exactly one runner at a time under a
// lease the runner keeps renewing, produces an ordered list of events (its
// results, opaque bytes to the board), and ends with a status. When a runner
// dies its lease runs out and another runner claims the job again: the job
// is re-run from its start, and the events it re-produces under sequence
// numbers already recorded are kept as first recorded, so every result is
// recorded once and followers never see a repeat.
//
// Implementations:
//   MemoryJobBoard (this header): one process, the embedded server;
//   postgres_job_board.h: rows in PostgreSQL shared by every replica.
//
// Contract shared by every implementation:
//   - Claims are exclusive: at any time at most one owner holds a job. A
//     lease that ran out leaves the job with its owner until another
//     runner claims it; an owner whose job was taken over gets
//     FAILED_PRECONDITION from Renew, AppendEvent and Finish (it must stop).
//   - A job's events are numbered 0, 1, 2, ... without gaps.
//   - A finished job (succeeded, failed or cancelled) never changes again.
//   - Every method is thread-safe.
#ifndef TRANSEG_CORE_STORE_JOB_BOARD_H_
#define TRANSEG_CORE_STORE_JOB_BOARD_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace transeg::store {

enum class JobState {
  kQueued,     // Submitted, or its runner's lease ran out: claimable.
  kRunning,    // Claimed; its owner holds an unexpired lease.
  kSucceeded,  // Finished with OK.
  kFailed,     // Finished with an error (the job's status).
  kCancelled,  // Cancelled before or while it ran.
};

// "queued", "running", "succeeded", "failed" or "cancelled".
const char* JobStateName(JobState state);

// True for the three final states.
bool IsFinished(JobState state);

struct JobRecord {
  // Unique name chosen by the submitter: 1-64 of [A-Za-z0-9_-].
  std::string id;
  // What the job does ("propagate", "select"): runners dispatch on it.
  std::string kind;
  // What to run, opaque to the board (the server's serialized request).
  std::string request;
  JobState state = JobState::kQueued;
  // Runner holding (or last holding) the lease; "" before the first claim.
  std::string owner;
  // How many times the job was claimed (1 + takeovers).
  int attempts = 0;
  // End of the current lease, ns since the Unix epoch; 0 when queued.
  int64_t lease_expiry_ns = 0;
  // Events recorded so far (their sequence numbers are 0..event_count-1).
  int64_t event_count = 0;
  // A finished job's status: OK, CANCELLED, or the error it failed with.
  absl::Status status;
  // Whether Cancel was asked while it ran (the runner stops at its next
  // Renew or AppendEvent, which answer CANCELLED).
  bool cancel_requested = false;
  int64_t created_ns = 0;
  int64_t updated_ns = 0;
};

struct JobEvent {
  int64_t seq = 0;
  std::string payload;
};

class JobBoard {
 public:
  virtual ~JobBoard() = default;

  // Records a new queued job.
  // Errors: INVALID_ARGUMENT for a bad id or an empty kind; ALREADY_EXISTS
  // when `id` is taken; UNAVAILABLE / INTERNAL on storage failure.
  virtual absl::Status Submit(const std::string& id, const std::string& kind,
                              const std::string& request) = 0;

  // Claims for `owner` the oldest claimable job of one of `kinds`: queued,
  // or running with an expired lease (its runner died). The job is then
  // running, owned by `owner` until now + `lease`, attempts + 1. Returns
  // std::nullopt when there is none. Concurrent claimants never get the
  // same job.
  virtual absl::StatusOr<std::optional<JobRecord>> ClaimNext(
      const std::string& owner, const std::vector<std::string>& kinds,
      absl::Duration lease) = 0;

  // Extends the lease of job `id` held by `owner` to now + `lease`. A zero
  // lease hands the job back: it is claimable at once (a replica shutting
  // down leaves its jobs to the others that way).
  // Errors: NOT_FOUND for an unknown job; CANCELLED when Cancel was asked
  // (the runner should Finish it with CANCELLED); FAILED_PRECONDITION when
  // `owner` no longer holds the job (taken over, or finished).
  virtual absl::Status Renew(const std::string& id, const std::string& owner,
                             absl::Duration lease) = 0;

  // Records event `seq` of job `id` held by `owner`. `seq` must be the next
  // number (event_count) or one already recorded; an already recorded one
  // is left as it was (a taken-over job re-producing its results) and OK is
  // returned.
  // Errors: as Renew; INVALID_ARGUMENT when `seq` would leave a gap.
  virtual absl::Status AppendEvent(const std::string& id,
                                   const std::string& owner, int64_t seq,
                                   const std::string& payload) = 0;

  // Ends job `id` held by `owner` with `status`: OK succeeded, CANCELLED
  // cancelled, anything else failed (code and message are kept).
  // Errors: NOT_FOUND; FAILED_PRECONDITION when `owner` no longer holds it.
  virtual absl::Status Finish(const std::string& id, const std::string& owner,
                              const absl::Status& status) = 0;

  // Cancels job `id`: a queued one ends cancelled at once; a running one
  // gets cancel_requested (its runner ends it); a finished one is left.
  // Errors: NOT_FOUND.
  virtual absl::Status Cancel(const std::string& id) = 0;

  // Errors: NOT_FOUND for an unknown job.
  virtual absl::StatusOr<JobRecord> GetJob(const std::string& id) const = 0;

  // Up to `limit` events of job `id` with seq >= `from`, in order.
  // Errors: NOT_FOUND for an unknown job.
  virtual absl::StatusOr<std::vector<JobEvent>> ListEvents(
      const std::string& id, int64_t from, int limit) const = 0;

  // Returns job `id` once it has more than `known_events` events or is
  // finished, or when `timeout` has passed (then as it is). Followers loop
  // on it instead of spinning on GetJob.
  // Errors: NOT_FOUND for an unknown job.
  virtual absl::StatusOr<JobRecord> AwaitChange(
      const std::string& id, int64_t known_events,
      absl::Duration timeout) const = 0;

  // Deletes jobs (and their events) that finished before `before`.
  // Returns how many were deleted.
  virtual absl::StatusOr<int64_t> PurgeFinished(absl::Time before) = 0;
};

// Returns OK when `id` is a valid job id, INVALID_ARGUMENT saying why not.
absl::Status ValidateJobId(const std::string& id);

// A JobBoard in this process's memory: jobs do not outlive it. What the
// embedded server (one process over SQLite) uses.
std::unique_ptr<JobBoard> NewMemoryJobBoard();

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_JOB_BOARD_H_
