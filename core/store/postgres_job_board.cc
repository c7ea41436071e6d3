#include "core/store/postgres_job_board.h"

#include <algorithm>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "core/store/postgres_connection.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// Now on the database's clock, ns since the Unix epoch: every replica's
// leases are measured on the same clock.
#define TRANSEG_PG_NOW_NS \
  "(extract(epoch from clock_timestamp()) * 1000000000)::bigint"

// The columns every job query selects, in the order JobFromRow reads them.
#define TRANSEG_PG_JOB_COLUMNS                                   \
  "id, kind, request, state, owner, attempts, lease_expiry_ns, " \
  "event_count, status_code, status_message, cancel_requested, " \
  "created_ns, updated_ns"

JobState StateFromName(const std::string& name) {
  for (JobState s :
       {JobState::kQueued, JobState::kRunning, JobState::kSucceeded,
        JobState::kFailed, JobState::kCancelled}) {
    if (name == JobStateName(s)) return s;
  }
  return JobState::kFailed;
}

JobRecord JobFromRow(const PgResult& r, int row) {
  JobRecord job;
  job.id = r.Text(row, 0);
  job.kind = r.Text(row, 1);
  job.request = r.Bytes(row, 2);
  job.state = StateFromName(r.Text(row, 3));
  job.owner = r.Text(row, 4);
  job.attempts = static_cast<int>(r.Int(row, 5));
  job.lease_expiry_ns = r.Int(row, 6);
  job.event_count = r.Int(row, 7);
  if (IsFinished(job.state)) {
    job.status = absl::Status(static_cast<absl::StatusCode>(r.Int(row, 8)),
                              r.Text(row, 9));
  }
  job.cancel_requested = r.Text(row, 10) == "t";
  job.created_ns = r.Int(row, 11);
  job.updated_ns = r.Int(row, 12);
  return job;
}

absl::Status UnknownJob(const std::string& id) {
  return absl::NotFoundError(absl::StrCat("unknown job ", id));
}

absl::Status NotHeld(const JobRecord& job, const std::string& owner) {
  return absl::FailedPreconditionError(
      absl::StrCat("job ", job.id, " is not held by '", owner, "' (",
                   JobStateName(job.state), ", owner '", job.owner, "')"));
}

class PostgresJobBoard final : public JobBoard {
 public:
  explicit PostgresJobBoard(std::unique_ptr<PgConnectionPool> pool)
      : pool_(std::move(pool)) {}

  absl::Status Submit(const std::string& id, const std::string& kind,
                      const std::string& request) override {
    TRANSEG_RETURN_IF_ERROR(ValidateJobId(id));
    TRANSEG_RETURN_IF_ERROR(ValidateKind(id, kind));
    int64_t inserted = 0;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("INSERT INTO jobs (id, kind, request, state, created_ns, "
                 "updated_ns) VALUES ($1, $2, $3, 'queued', " TRANSEG_PG_NOW_NS
                 ", " TRANSEG_PG_NOW_NS ") ON CONFLICT (id) DO NOTHING",
                 {id, kind, PgValue::Bytes(request)}));
      inserted = r.affected_rows();
      return absl::OkStatus();
    }));
    if (inserted == 0) {
      return absl::AlreadyExistsError(absl::StrCat("job ", id, " exists"));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::optional<JobRecord>> ClaimNext(
      const std::string& owner, const std::vector<std::string>& kinds,
      absl::Duration lease) override {
    for (const std::string& kind : kinds) {
      TRANSEG_RETURN_IF_ERROR(ValidateKind("(claim)", kind));
    }
    std::optional<JobRecord> claimed;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      claimed.reset();
      // SKIP LOCKED: a row another replica is claiming right now is
      // passed over instead of waited for.
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("UPDATE jobs SET state = 'running', owner = $1, attempts = "
                 "attempts + 1, lease_expiry_ns = " TRANSEG_PG_NOW_NS
                 " + $2, updated_ns = " TRANSEG_PG_NOW_NS
                 " WHERE id = (SELECT id FROM jobs WHERE kind = "
                 "ANY(string_to_array($3, ',')) AND (state = 'queued' OR "
                 "(state = 'running' AND lease_expiry_ns <= " TRANSEG_PG_NOW_NS
                 ")) ORDER BY submit_order LIMIT 1 FOR UPDATE SKIP LOCKED) "
                 "RETURNING " TRANSEG_PG_JOB_COLUMNS,
                 {owner, absl::ToInt64Nanoseconds(lease),
                  absl::StrJoin(kinds, ",")}));
      if (r.rows() == 1) claimed = JobFromRow(r, 0);
      return absl::OkStatus();
    }));
    return claimed;
  }

  absl::Status Renew(const std::string& id, const std::string& owner,
                     absl::Duration lease) override {
    std::optional<bool> cancel_requested;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      cancel_requested.reset();
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("UPDATE jobs SET lease_expiry_ns = " TRANSEG_PG_NOW_NS
                 " + $3 WHERE id = $1 AND owner = $2 AND state = 'running' "
                 "RETURNING cancel_requested",
                 {id, owner, absl::ToInt64Nanoseconds(lease)}));
      if (r.rows() == 1) cancel_requested = r.Text(0, 0) == "t";
      return absl::OkStatus();
    }));
    if (!cancel_requested.has_value()) return NotHeldBy(id, owner);
    if (*cancel_requested) {
      return absl::CancelledError(absl::StrCat("job ", id, " was cancelled"));
    }
    return absl::OkStatus();
  }

  absl::Status AppendEvent(const std::string& id, const std::string& owner,
                           int64_t seq, const std::string& payload) override {
    return pool_->Transact([&](PgConnection& c) -> absl::Status {
      // The row lock orders this against claims, cancels and other
      // appends: the owner checked here is the owner when it commits.
      TRANSEG_ASSIGN_OR_RETURN(PgResult r,
                               c.Exec("SELECT " TRANSEG_PG_JOB_COLUMNS
                                      " FROM jobs WHERE id = $1 FOR UPDATE",
                                      {id}));
      if (r.rows() == 0) return UnknownJob(id);
      const JobRecord job = JobFromRow(r, 0);
      if (job.state != JobState::kRunning || job.owner != owner) {
        return NotHeld(job, owner);
      }
      if (job.cancel_requested) {
        return absl::CancelledError(absl::StrCat("job ", id, " was cancelled"));
      }
      if (seq < 0 || seq > job.event_count) {
        return absl::InvalidArgumentError(
            absl::StrCat("job ", id, ": event ", seq,
                         " would leave a gap after ", job.event_count));
      }
      if (seq < job.event_count) return absl::OkStatus();  // Recorded once.
      TRANSEG_RETURN_IF_ERROR(
          c.Exec("INSERT INTO job_events (job_id, seq, payload) VALUES ($1, "
                 "$2, $3)",
                 {id, seq, PgValue::Bytes(payload)})
              .status());
      return c
          .Exec(
              "UPDATE jobs SET event_count = $2, updated_ns "
              "= " TRANSEG_PG_NOW_NS " WHERE id = $1",
              {id, seq + 1})
          .status();
    });
  }

  absl::Status Finish(const std::string& id, const std::string& owner,
                      const absl::Status& status) override {
    const JobState state = status.ok() ? JobState::kSucceeded
                           : status.code() == absl::StatusCode::kCancelled
                               ? JobState::kCancelled
                               : JobState::kFailed;
    int64_t updated = 0;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("UPDATE jobs SET state = $3, status_code = $4, "
                 "status_message = $5, lease_expiry_ns = 0, updated_ns "
                 "= " TRANSEG_PG_NOW_NS
                 " WHERE id = $1 AND owner = $2 AND state = 'running'",
                 {id, owner, JobStateName(state),
                  static_cast<int64_t>(status.code()),
                  std::string(status.message())}));
      updated = r.affected_rows();
      return absl::OkStatus();
    }));
    if (updated == 0) return NotHeldBy(id, owner);
    return absl::OkStatus();
  }

  absl::Status Cancel(const std::string& id) override {
    int64_t updated = 0;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      // In SET, `state` is the row's value before this update.
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("UPDATE jobs SET "
                 "status_code = CASE WHEN state = 'queued' THEN $2 ELSE "
                 "status_code END, "
                 "status_message = CASE WHEN state = 'queued' THEN $3 ELSE "
                 "status_message END, "
                 "cancel_requested = (state = 'running'), "
                 "state = CASE WHEN state = 'queued' THEN 'cancelled' ELSE "
                 "state END, updated_ns = " TRANSEG_PG_NOW_NS
                 " WHERE id = $1 AND state IN ('queued', 'running')",
                 {id, static_cast<int64_t>(absl::StatusCode::kCancelled),
                  absl::StrCat("job ", id, " cancelled")}));
      updated = r.affected_rows();
      return absl::OkStatus();
    }));
    if (updated == 0) return GetJob(id).status();  // Finished, or unknown.
    return absl::OkStatus();
  }

  absl::StatusOr<JobRecord> GetJob(const std::string& id) const override {
    std::optional<JobRecord> job;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      job.reset();
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("SELECT " TRANSEG_PG_JOB_COLUMNS " FROM jobs WHERE id = $1",
                 {id}));
      if (r.rows() == 1) job = JobFromRow(r, 0);
      return absl::OkStatus();
    }));
    if (!job.has_value()) return UnknownJob(id);
    return *std::move(job);
  }

  absl::StatusOr<std::vector<JobEvent>> ListEvents(const std::string& id,
                                                   int64_t from,
                                                   int limit) const override {
    std::vector<JobEvent> events;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      events.clear();
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("SELECT seq, payload FROM job_events WHERE job_id = $1 AND "
                 "seq >= $2 ORDER BY seq LIMIT $3",
                 {id, from, static_cast<int64_t>(limit)}));
      for (int i = 0; i < r.rows(); ++i) {
        events.push_back({r.Int(i, 0), r.Bytes(i, 1)});
      }
      return absl::OkStatus();
    }));
    if (events.empty()) TRANSEG_RETURN_IF_ERROR(GetJob(id).status());
    return events;
  }

  absl::StatusOr<JobRecord> AwaitChange(const std::string& id,
                                        int64_t known_events,
                                        absl::Duration timeout) const override {
    constexpr absl::Duration kPoll = absl::Milliseconds(50);
    const absl::Time deadline = absl::Now() + timeout;
    while (true) {
      TRANSEG_ASSIGN_OR_RETURN(JobRecord job, GetJob(id));
      if (job.event_count > known_events || IsFinished(job.state) ||
          absl::Now() >= deadline) {
        return job;
      }
      absl::SleepFor(std::min(kPoll, deadline - absl::Now()));
    }
  }

  absl::StatusOr<int64_t> PurgeFinished(absl::Time before) override {
    int64_t deleted = 0;
    TRANSEG_RETURN_IF_ERROR(pool_->Run([&](PgConnection& c) -> absl::Status {
      // job_events go with their job (ON DELETE CASCADE).
      TRANSEG_ASSIGN_OR_RETURN(
          PgResult r,
          c.Exec("DELETE FROM jobs WHERE state IN ('succeeded', 'failed', "
                 "'cancelled') AND updated_ns < $1",
                 {absl::ToUnixNanos(before)}));
      deleted = r.affected_rows();
      return absl::OkStatus();
    }));
    return deleted;
  }

 private:
  // Kinds travel to ClaimNext's query joined by ',': they are plain words.
  static absl::Status ValidateKind(const std::string& id,
                                   const std::string& kind) {
    bool ok = !kind.empty();
    for (char c : kind) ok = ok && ((c >= 'a' && c <= 'z') || c == '_');
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          "job ", id, ": kind '", kind, "' is not a word of [a-z_]"));
    }
    return absl::OkStatus();
  }

  // The error of Renew or Finish that touched no row: NOT_FOUND, or
  // FAILED_PRECONDITION naming who holds the job now.
  absl::Status NotHeldBy(const std::string& id,
                         const std::string& owner) const {
    TRANSEG_ASSIGN_OR_RETURN(const JobRecord job, GetJob(id));
    return NotHeld(job, owner);
  }

  const std::unique_ptr<PgConnectionPool> pool_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<JobBoard>> OpenPostgresJobBoard(
    const PostgresJobBoardOptions& options) {
  TRANSEG_ASSIGN_OR_RETURN(PgConninfo info,
                           PgConninfo::Parse(options.conninfo));
  auto pool = std::make_unique<PgConnectionPool>(info, options.pool_size,
                                                 options.connect_timeout_s);
  TRANSEG_RETURN_IF_ERROR(pool->Run([&](PgConnection& c) -> absl::Status {
    TRANSEG_ASSIGN_OR_RETURN(
        PgResult r, c.Exec("SELECT to_regclass('job_events') IS NOT NULL"));
    if (r.Text(0, 0) != "t") {
      return absl::FailedPreconditionError(
          absl::StrCat("database ", info.where(),
                       " has no job tables: open the PostgreSQL store first"));
    }
    return absl::OkStatus();
  }));
  return std::unique_ptr<JobBoard>(new PostgresJobBoard(std::move(pool)));
}

}  // namespace transeg::store

#undef TRANSEG_PG_JOB_COLUMNS
#undef TRANSEG_PG_NOW_NS
