// File: server/jobs/job_runner.h
//
// Runs the jobs of a JobBoard (core/store/job_board.h) on this replica and
// follows any job's events for a stream. Every replica over one board runs
// a JobRunner: idle workers claim queued jobs (and jobs whose runner died,
// once its lease ran out), so work spreads over the replicas, and a call on
// any replica can stream any job's results with FollowJob.
#ifndef TRANSEG_SERVER_JOBS_JOB_RUNNER_H_
#define TRANSEG_SERVER_JOBS_JOB_RUNNER_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/store/job_board.h"

namespace transeg::server {

struct JobRunnerOptions {
  // Names this replica in the board (JobRecord::owner) and in ListModels.
  std::string replica_id = "replica";
  // Jobs this replica runs at once.
  int workers = 2;
  // How long a claim lasts without renewal: a replica that dies leaves its
  // jobs to the others this long after its last renewal. Renewed every
  // lease / 3.
  absl::Duration lease = absl::Seconds(15);
  // How often an idle worker looks for jobs submitted on other replicas
  // (jobs submitted on this one wake it at once).
  absl::Duration poll_interval = absl::Milliseconds(500);
  // Finished jobs (and their events) stay on the board this long, so that
  // a follower that reconnects late still gets the whole stream; then a
  // runner purges them (every replica tries once per `retention / 24`).
  absl::Duration retention = absl::Hours(24);
};

// What a running job's handler uses to publish results and learn that it
// must stop.
class JobContext {
 public:
  JobContext(store::JobBoard* board, store::JobRecord job, std::string owner)
      : board_(board), job_(std::move(job)), owner_(std::move(owner)) {}

  const store::JobRecord& job() const { return job_; }

  // Records the job's next event (durable in the board before it returns).
  // Events the job produced on an earlier attempt are kept as recorded
  // then (JobBoard::AppendEvent). Errors: CANCELLED when the job was
  // cancelled, FAILED_PRECONDITION when another replica took it over;
  // either way the handler must return at once (with that status).
  absl::Status Emit(const std::string& payload);

  // True once the job was cancelled or taken over, or this replica shuts
  // down; handlers check it between units of work. It asks the board at
  // most every kCheckInterval, so a cancellation is seen within that much
  // of the handler's next check, whatever the lease.
  bool stopped() const;
  static constexpr absl::Duration kCheckInterval = absl::Milliseconds(100);

  // Makes stopped() true with `why` (the first reason is kept). The
  // runner calls it when a renewal says the job was cancelled or taken
  // over, and with UNAVAILABLE when this replica shuts down.
  void StopWith(const absl::Status& why) const;

  // The status that stopped the job (CANCELLED, FAILED_PRECONDITION or
  // UNAVAILABLE), OK while it runs.
  absl::Status stop_status() const;

 private:
  store::JobBoard* const board_;
  const store::JobRecord job_;
  const std::string owner_;
  int64_t next_seq_ = 0;
  mutable std::atomic<bool> stopped_{false};
  mutable absl::Mutex mu_;
  mutable absl::Status stop_status_ ABSL_GUARDED_BY(mu_);
  mutable absl::Time next_check_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
};

// Runs one job to its end: returns OK, or the error the job fails with.
using JobHandler = std::function<absl::Status(JobContext& context)>;

class JobRunner {
 public:
  // `board` is not owned and must outlive the runner. `handlers` maps the
  // job kinds this replica runs to their handlers.
  JobRunner(store::JobBoard* board, JobRunnerOptions options,
            std::map<std::string, JobHandler> handlers);
  // Stop()s.
  ~JobRunner();

  JobRunner(const JobRunner&) = delete;
  JobRunner& operator=(const JobRunner&) = delete;

  // Starts the workers and the lease renewal.
  void Start();

  // Wakes an idle worker: a job was just submitted on this replica.
  void Wake();

  // Stops claiming, asks the running jobs' handlers to stop (their
  // contexts report stopped() with UNAVAILABLE), waits for them, hands
  // their jobs back to the board unfinished (claimable at once: another
  // replica re-runs them) and joins the threads.
  void Stop();

  const JobRunnerOptions& options() const { return options_; }

 private:
  void WorkerLoop();
  void RenewLoop();
  void Run(store::JobRecord job);

  store::JobBoard* const board_;
  const JobRunnerOptions options_;
  const std::map<std::string, JobHandler> handlers_;
  std::vector<std::string> kinds_;

  absl::Mutex mu_;
  absl::CondVar wake_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int64_t wakeups_ ABSL_GUARDED_BY(mu_) = 0;
  // The contexts of the jobs running here, renewed by RenewLoop.
  std::vector<std::shared_ptr<JobContext>> running_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> threads_;
};

// Streams job `id`'s events in order, from event `from`, to `deliver`
// until the job has finished and every event was delivered, then returns
// the job's status (OK, CANCELLED, or the error it failed with). Returns
// early with `deliver`'s error when it fails, and with CANCELLED when
// `cancelled` becomes true (checked at least every `check_interval`).
// Errors: NOT_FOUND for an unknown job; the board's errors.
absl::Status FollowJob(
    const store::JobBoard& board, const std::string& id, int64_t from,
    const std::function<absl::Status(const store::JobEvent& event)>& deliver,
    const std::function<bool()>& cancelled,
    absl::Duration check_interval = absl::Milliseconds(200));

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_JOBS_JOB_RUNNER_H_
