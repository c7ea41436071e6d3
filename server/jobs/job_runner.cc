#include "server/jobs/job_runner.h"

#include <cstdio>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::server {
namespace {

// The runner's trouble goes to stderr, as the server's other messages.
void Warn(const std::string& message) {
  std::fprintf(stderr, "transeg-server: %s\n", message.c_str());
}

}  // namespace

absl::Status JobContext::Emit(const std::string& payload) {
  if (stopped()) return stop_status();
  absl::Status status =
      board_->AppendEvent(job_.id, owner_, next_seq_, payload);
  if (status.code() == absl::StatusCode::kCancelled ||
      status.code() == absl::StatusCode::kFailedPrecondition) {
    StopWith(status);
  }
  if (status.ok()) ++next_seq_;
  return status;
}

bool JobContext::stopped() const {
  if (stopped_.load()) return true;
  {
    absl::MutexLock lock(&mu_);
    const absl::Time now = absl::Now();
    if (now < next_check_) return false;
    next_check_ = now + kCheckInterval;
  }
  absl::StatusOr<store::JobRecord> job = board_->GetJob(job_.id);
  if (job.ok() && job->cancel_requested) {
    StopWith(
        absl::CancelledError(absl::StrCat("job ", job_.id, " was cancelled")));
  } else if (job.ok() && (job->state != store::JobState::kRunning ||
                          job->owner != owner_)) {
    StopWith(absl::FailedPreconditionError(absl::StrCat(
        "job ", job_.id, " was taken over by '", job->owner, "'")));
  }
  // A board that cannot be asked (PostgreSQL restarting) stops nothing:
  // the lease renewal decides.
  return stopped_.load();
}

void JobContext::StopWith(const absl::Status& why) const {
  absl::MutexLock lock(&mu_);
  if (stopped_.load()) return;
  stop_status_ = why;
  stopped_.store(true);
}

absl::Status JobContext::stop_status() const {
  absl::MutexLock lock(&mu_);
  return stop_status_;
}

JobRunner::JobRunner(store::JobBoard* board, JobRunnerOptions options,
                     std::map<std::string, JobHandler> handlers)
    : board_(board),
      options_(std::move(options)),
      handlers_(std::move(handlers)) {
  for (const auto& [kind, handler] : handlers_) kinds_.push_back(kind);
}

JobRunner::~JobRunner() { Stop(); }

void JobRunner::Start() {
  for (int i = 0; i < options_.workers; ++i) {
    threads_.emplace_back([this] { WorkerLoop(); });
  }
  threads_.emplace_back([this] { RenewLoop(); });
}

void JobRunner::Wake() {
  absl::MutexLock lock(&mu_);
  ++wakeups_;
  wake_.SignalAll();
}

void JobRunner::Stop() {
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return;
    stopping_ = true;
    for (const std::shared_ptr<JobContext>& context : running_) {
      context->StopWith(absl::UnavailableError(
          absl::StrCat("replica ", options_.replica_id, " is shutting down")));
    }
    wake_.SignalAll();
  }
  for (std::thread& t : threads_) t.join();
  threads_.clear();
}

void JobRunner::WorkerLoop() {
  while (true) {
    int64_t seen;
    {
      absl::MutexLock lock(&mu_);
      if (stopping_) return;
      seen = wakeups_;
    }
    absl::StatusOr<std::optional<store::JobRecord>> job =
        board_->ClaimNext(options_.replica_id, kinds_, options_.lease);
    if (!job.ok()) {
      Warn(absl::StrCat("job runner ", options_.replica_id,
                        ": cannot claim jobs: ", job.status().ToString()));
    } else if (job->has_value()) {
      Run(std::move(**job));
      continue;
    }
    absl::MutexLock lock(&mu_);
    const absl::Time deadline = absl::Now() + options_.poll_interval;
    while (!stopping_ && wakeups_ == seen &&
           !wake_.WaitWithDeadline(&mu_, deadline)) {
    }
  }
}

void JobRunner::Run(store::JobRecord job) {
  const std::string id = job.id;
  const std::string kind = job.kind;
  auto context =
      std::make_shared<JobContext>(board_, std::move(job), options_.replica_id);
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) {
      context->StopWith(absl::UnavailableError("shutting down"));
    }
    running_.push_back(context);
  }
  absl::Status status;
  if (!context->stopped()) {
    auto handler = handlers_.find(kind);
    status = handler == handlers_.end()
                 ? absl::UnimplementedError(
                       absl::StrCat("replica ", options_.replica_id,
                                    " runs no jobs of kind '", kind, "'"))
                 : handler->second(*context);
  }
  {
    absl::MutexLock lock(&mu_);
    std::erase(running_, context);
  }
  const absl::Status stop = context->stop_status();
  absl::Status ended;
  if (stop.code() == absl::StatusCode::kUnavailable) {
    // This replica is shutting down: the job goes back, unfinished, to be
    // re-run elsewhere.
    ended = board_->Renew(id, options_.replica_id, absl::ZeroDuration());
  } else if (stop.code() == absl::StatusCode::kFailedPrecondition) {
    return;  // Taken over: the new owner finishes it.
  } else {
    // A job cancelled after its last result still succeeded.
    ended = board_->Finish(
        id, options_.replica_id,
        !status.ok() && stop.code() == absl::StatusCode::kCancelled ? stop
                                                                    : status);
  }
  if (!ended.ok()) {
    Warn(absl::StrCat("job ", id, " on ", options_.replica_id, ": ",
                      ended.ToString()));
  }
}

void JobRunner::RenewLoop() {
  const absl::Duration period = options_.lease / 3;
  absl::Time next = absl::Now() + period;
  absl::Time next_purge = absl::Now();
  while (true) {
    if (absl::Now() >= next_purge) {
      next_purge = absl::Now() + options_.retention / 24;
      absl::StatusOr<int64_t> purged =
          board_->PurgeFinished(absl::Now() - options_.retention);
      if (!purged.ok()) {
        Warn(absl::StrCat(
            "job runner ", options_.replica_id,
            ": purging finished jobs: ", purged.status().ToString()));
      }
    }
    std::vector<std::shared_ptr<JobContext>> running;
    {
      absl::MutexLock lock(&mu_);
      while (!stopping_ && absl::Now() < next) {
        wake_.WaitWithDeadline(&mu_, next);
      }
      if (stopping_) return;
      running = running_;
    }
    next = absl::Now() + period;
    for (const std::shared_ptr<JobContext>& context : running) {
      const absl::Status renewed =
          board_->Renew(context->job().id, options_.replica_id, options_.lease);
      // A board that cannot be reached (PostgreSQL restarting) is retried
      // at the next period; cancellation and takeover stop the handler.
      if (renewed.code() == absl::StatusCode::kCancelled ||
          renewed.code() == absl::StatusCode::kFailedPrecondition ||
          renewed.code() == absl::StatusCode::kNotFound) {
        context->StopWith(renewed);
      } else if (!renewed.ok()) {
        Warn(absl::StrCat("job ", context->job().id,
                          ": lease renewal: ", renewed.ToString()));
      }
    }
  }
}

absl::Status FollowJob(
    const store::JobBoard& board, const std::string& id, int64_t from,
    const std::function<absl::Status(const store::JobEvent& event)>& deliver,
    const std::function<bool()>& cancelled, absl::Duration check_interval) {
  constexpr int kBatch = 64;
  int64_t next = from;
  while (true) {
    if (cancelled()) {
      return absl::CancelledError(
          absl::StrCat("following job ", id, " was cancelled"));
    }
    TRANSEG_ASSIGN_OR_RETURN(store::JobRecord job,
                             board.AwaitChange(id, next, check_interval));
    if (job.event_count > next) {
      TRANSEG_ASSIGN_OR_RETURN(std::vector<store::JobEvent> events,
                               board.ListEvents(id, next, kBatch));
      for (const store::JobEvent& event : events) {
        TRANSEG_RETURN_IF_ERROR(deliver(event));
        next = event.seq + 1;
        if (cancelled()) break;
      }
      continue;
    }
    if (store::IsFinished(job.state)) return job.status;
  }
}

}  // namespace transeg::server
