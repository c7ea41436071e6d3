// The JobBoard contract (core/store/job_board.h), run against every
// implementation: JobBoardFactories() lists them.
#include "core/store/job_board.h"

#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "core/store/postgres_connection.h"
#include "core/store/postgres_job_board.h"
#include "core/store/postgres_schema.h"
#include "gtest/gtest.h"
#include "tests/testing/postgres_server.h"

namespace transeg::store {
namespace {

struct JobBoardFactory {
  std::string name;
  // Returns a fresh, empty board, or nullptr with `skip` set to the reason
  // the backend cannot run here.
  std::function<std::unique_ptr<JobBoard>(std::string* skip)> make;
};

// A board in a fresh database of the test binary's PostgreSQL server, its
// schema made as the store makes it (the migration connection opens and
// closes here).
std::unique_ptr<JobBoard> PostgresBoard(std::string* skip) {
  absl::StatusOr<testing::PostgresServer*> server =
      testing::SharedPostgresServer();
  if (absl::IsNotFound(server.status())) {
    *skip = std::string(server.status().message());
    return nullptr;
  }
  EXPECT_TRUE(server.ok()) << server.status();
  if (!server.ok()) return nullptr;
  absl::StatusOr<std::string> db = (*server)->CreateDatabase();
  EXPECT_TRUE(db.ok()) << db.status();
  if (!db.ok()) return nullptr;
  absl::StatusOr<PgConninfo> info = PgConninfo::Parse(*db);
  EXPECT_TRUE(info.ok()) << info.status();
  absl::StatusOr<std::unique_ptr<PgConnection>> conn =
      PgConnection::Open(*info, 10);
  EXPECT_TRUE(conn.ok()) << conn.status();
  if (!conn.ok()) return nullptr;
  const absl::Status migrated = MigratePostgresSchema(**conn);
  EXPECT_TRUE(migrated.ok()) << migrated;
  absl::StatusOr<std::unique_ptr<JobBoard>> board =
      OpenPostgresJobBoard({.conninfo = *db});
  EXPECT_TRUE(board.ok()) << board.status();
  return board.ok() ? *std::move(board) : nullptr;
}

std::vector<JobBoardFactory> JobBoardFactories() {
  return {{"memory", [](std::string*) { return NewMemoryJobBoard(); }},
          {"postgres", PostgresBoard}};
}

class JobBoardTest : public ::testing::TestWithParam<JobBoardFactory> {
 protected:
  void SetUp() override {
    std::string skip;
    board_ = GetParam().make(&skip);
    if (!skip.empty()) GTEST_SKIP() << skip;
    ASSERT_NE(board_, nullptr);
  }
  std::unique_ptr<JobBoard> board_;
};

const std::vector<std::string> kPropagate = {"propagate"};
constexpr absl::Duration kLease = absl::Seconds(30);

TEST_P(JobBoardTest, SubmitClaimEmitFinish) {
  ASSERT_TRUE(board_->Submit("job-1", "propagate", "request bytes").ok());
  EXPECT_EQ(board_->Submit("job-1", "propagate", "again").code(),
            absl::StatusCode::kAlreadyExists);
  absl::StatusOr<JobRecord> queued = board_->GetJob("job-1");
  ASSERT_TRUE(queued.ok()) << queued.status();
  EXPECT_EQ(queued->state, JobState::kQueued);
  EXPECT_EQ(queued->request, "request bytes");

  absl::StatusOr<std::optional<JobRecord>> claimed =
      board_->ClaimNext("replica-a", kPropagate, kLease);
  ASSERT_TRUE(claimed.ok()) << claimed.status();
  ASSERT_TRUE(claimed->has_value());
  EXPECT_EQ((*claimed)->id, "job-1");
  EXPECT_EQ((*claimed)->state, JobState::kRunning);
  EXPECT_EQ((*claimed)->owner, "replica-a");
  EXPECT_EQ((*claimed)->attempts, 1);
  EXPECT_EQ((*claimed)->request, "request bytes");
  // Nothing else to claim.
  EXPECT_FALSE(board_->ClaimNext("replica-b", kPropagate, kLease)->has_value());

  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(
        board_->AppendEvent("job-1", "replica-a", i, absl::StrCat("e", i))
            .ok());
  }
  EXPECT_EQ(board_->AppendEvent("job-1", "replica-a", 5, "gap").code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(board_->Renew("job-1", "replica-a", kLease).ok());
  ASSERT_TRUE(board_->Finish("job-1", "replica-a", absl::OkStatus()).ok());

  absl::StatusOr<JobRecord> done = board_->GetJob("job-1");
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->state, JobState::kSucceeded);
  EXPECT_TRUE(done->status.ok());
  EXPECT_EQ(done->event_count, 3);
  absl::StatusOr<std::vector<JobEvent>> events =
      board_->ListEvents("job-1", 1, 10);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 2u);
  EXPECT_EQ((*events)[0].seq, 1);
  EXPECT_EQ((*events)[0].payload, "e1");
  EXPECT_EQ((*events)[1].payload, "e2");
  EXPECT_EQ(board_->ListEvents("job-1", 0, 1)->size(), 1u);
  // A finished job never changes again.
  EXPECT_EQ(board_->AppendEvent("job-1", "replica-a", 3, "late").code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(board_->Finish("job-1", "replica-a", absl::OkStatus()).code(),
            absl::StatusCode::kFailedPrecondition);
}

// Requests and events are serialized protos: any bytes, NULs included.
TEST_P(JobBoardTest, BinaryRequestsAndEventsRoundTrip) {
  const std::string bytes("\0\x01\xff\xfe binary \0", 13);
  ASSERT_TRUE(board_->Submit("bin", "propagate", bytes).ok());
  ASSERT_TRUE(board_->ClaimNext("a", kPropagate, kLease)->has_value());
  ASSERT_TRUE(board_->AppendEvent("bin", "a", 0, bytes).ok());
  EXPECT_EQ(board_->GetJob("bin")->request, bytes);
  EXPECT_EQ((*board_->ListEvents("bin", 0, 1))[0].payload, bytes);
}

TEST_P(JobBoardTest, FailureKeepsCodeAndMessage) {
  ASSERT_TRUE(board_->Submit("job-f", "propagate", "").ok());
  ASSERT_TRUE(board_->ClaimNext("a", kPropagate, kLease)->has_value());
  ASSERT_TRUE(board_
                  ->Finish("job-f", "a",
                           absl::FailedPreconditionError("no annotations"))
                  .ok());
  absl::StatusOr<JobRecord> job = board_->GetJob("job-f");
  ASSERT_TRUE(job.ok());
  EXPECT_EQ(job->state, JobState::kFailed);
  EXPECT_EQ(job->status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(job->status.message(), "no annotations");
}

TEST_P(JobBoardTest, BadIdsAndUnknownJobs) {
  EXPECT_EQ(board_->Submit("", "propagate", "").code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(board_->Submit("a/b", "propagate", "").code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(board_->Submit(std::string(65, 'a'), "propagate", "").code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(board_->Submit("ok", "", "").code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(board_->GetJob("nope").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(board_->Cancel("nope").code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(board_->Renew("nope", "a", kLease).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(board_->ListEvents("nope", 0, 1).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_P(JobBoardTest, ClaimsTheOldestOfTheAskedKinds) {
  ASSERT_TRUE(board_->Submit("s1", "select", "").ok());
  ASSERT_TRUE(board_->Submit("p1", "propagate", "").ok());
  ASSERT_TRUE(board_->Submit("p2", "propagate", "").ok());
  EXPECT_EQ((*board_->ClaimNext("a", kPropagate, kLease))->id, "p1");
  EXPECT_EQ((*board_->ClaimNext("a", kPropagate, kLease))->id, "p2");
  EXPECT_FALSE(board_->ClaimNext("a", kPropagate, kLease)->has_value());
  EXPECT_EQ((*board_->ClaimNext("a", {"select", "propagate"}, kLease))->id,
            "s1");
}

// A runner that dies stops renewing: once its lease ran out another runner
// claims the job, re-runs it, and the events it re-produces are kept as
// first recorded; the old owner is told to stop.
TEST_P(JobBoardTest, ExpiredLeaseIsTakenOverAndEventsStayOnce) {
  ASSERT_TRUE(board_->Submit("job-t", "propagate", "").ok());
  // 1 s: the appends and the claim below fit in it on a loaded machine.
  ASSERT_TRUE(
      board_->ClaimNext("dead", kPropagate, absl::Seconds(1))->has_value());
  ASSERT_TRUE(board_->AppendEvent("job-t", "dead", 0, "first-0").ok());
  ASSERT_TRUE(board_->AppendEvent("job-t", "dead", 1, "first-1").ok());
  // Not expired yet: not claimable.
  EXPECT_FALSE(board_->ClaimNext("b", kPropagate, kLease)->has_value());
  absl::SleepFor(absl::Milliseconds(1100));
  // Expired but unclaimed: still its owner's.
  EXPECT_TRUE(board_->Renew("job-t", "dead", absl::Milliseconds(1)).ok());
  absl::SleepFor(absl::Milliseconds(50));
  absl::StatusOr<std::optional<JobRecord>> taken =
      board_->ClaimNext("b", kPropagate, kLease);
  ASSERT_TRUE(taken.ok() && taken->has_value());
  EXPECT_EQ((*taken)->attempts, 2);
  EXPECT_EQ((*taken)->event_count, 2);
  EXPECT_EQ(board_->Renew("job-t", "dead", kLease).code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(board_->AppendEvent("job-t", "dead", 2, "x").code(),
            absl::StatusCode::kFailedPrecondition);
  // The re-run produces events 0, 1, 2: the first two stay as recorded.
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(
        board_->AppendEvent("job-t", "b", i, absl::StrCat("second-", i)).ok());
  }
  ASSERT_TRUE(board_->Finish("job-t", "b", absl::OkStatus()).ok());
  absl::StatusOr<std::vector<JobEvent>> events =
      board_->ListEvents("job-t", 0, 10);
  ASSERT_TRUE(events.ok());
  ASSERT_EQ(events->size(), 3u);
  EXPECT_EQ((*events)[0].payload, "first-0");
  EXPECT_EQ((*events)[1].payload, "first-1");
  EXPECT_EQ((*events)[2].payload, "second-2");
}

TEST_P(JobBoardTest, CancelQueuedAndRunning) {
  ASSERT_TRUE(board_->Submit("q", "propagate", "").ok());
  ASSERT_TRUE(board_->Cancel("q").ok());
  EXPECT_EQ(board_->GetJob("q")->state, JobState::kCancelled);
  EXPECT_FALSE(board_->ClaimNext("a", kPropagate, kLease)->has_value());

  ASSERT_TRUE(board_->Submit("r", "propagate", "").ok());
  ASSERT_TRUE(board_->ClaimNext("a", kPropagate, kLease)->has_value());
  ASSERT_TRUE(board_->Cancel("r").ok());
  EXPECT_TRUE(board_->GetJob("r")->cancel_requested);
  EXPECT_EQ(board_->Renew("r", "a", kLease).code(),
            absl::StatusCode::kCancelled);
  EXPECT_EQ(board_->AppendEvent("r", "a", 0, "x").code(),
            absl::StatusCode::kCancelled);
  ASSERT_TRUE(
      board_->Finish("r", "a", absl::CancelledError("stopped by client")).ok());
  EXPECT_EQ(board_->GetJob("r")->state, JobState::kCancelled);
  // Cancelling a finished job leaves it.
  ASSERT_TRUE(board_->Cancel("r").ok());
  EXPECT_EQ(board_->GetJob("r")->status.message(), "stopped by client");
}

TEST_P(JobBoardTest, AwaitChangeWakesOnEventsAndTimesOut) {
  ASSERT_TRUE(board_->Submit("w", "propagate", "").ok());
  ASSERT_TRUE(board_->ClaimNext("a", kPropagate, kLease)->has_value());
  const absl::Time start = absl::Now();
  absl::StatusOr<JobRecord> idle =
      board_->AwaitChange("w", 0, absl::Milliseconds(150));
  ASSERT_TRUE(idle.ok());
  EXPECT_EQ(idle->event_count, 0);
  EXPECT_GE(absl::Now() - start, absl::Milliseconds(140));

  std::thread producer([&] {
    absl::SleepFor(absl::Milliseconds(50));
    ASSERT_TRUE(board_->AppendEvent("w", "a", 0, "e0").ok());
  });
  absl::StatusOr<JobRecord> woke =
      board_->AwaitChange("w", 0, absl::Seconds(20));
  producer.join();
  ASSERT_TRUE(woke.ok());
  EXPECT_EQ(woke->event_count, 1);
  ASSERT_TRUE(board_->Finish("w", "a", absl::OkStatus()).ok());
  // A finished job returns at once.
  EXPECT_EQ(board_->AwaitChange("w", 1, absl::Seconds(20))->state,
            JobState::kSucceeded);
}

// Many runners claiming at once never get the same job.
TEST_P(JobBoardTest, ConcurrentClaimsAreExclusive) {
  constexpr int kJobs = 40;
  for (int i = 0; i < kJobs; ++i) {
    ASSERT_TRUE(board_->Submit(absl::StrCat("c", i), "propagate", "").ok());
  }
  std::mutex mu;
  std::vector<std::string> claimed;
  std::vector<std::thread> runners;
  for (int r = 0; r < 4; ++r) {
    runners.emplace_back([&, r] {
      while (true) {
        absl::StatusOr<std::optional<JobRecord>> job =
            board_->ClaimNext(absl::StrCat("r", r), kPropagate, kLease);
        ASSERT_TRUE(job.ok()) << job.status();
        if (!job->has_value()) return;
        std::lock_guard<std::mutex> lock(mu);
        claimed.push_back((*job)->id);
      }
    });
  }
  for (std::thread& t : runners) t.join();
  EXPECT_EQ(claimed.size(), static_cast<size_t>(kJobs));
  EXPECT_EQ(std::set<std::string>(claimed.begin(), claimed.end()).size(),
            static_cast<size_t>(kJobs));
}

TEST_P(JobBoardTest, PurgeFinishedKeepsUnfinished) {
  ASSERT_TRUE(board_->Submit("old", "propagate", "").ok());
  ASSERT_TRUE(board_->Submit("live", "propagate", "").ok());
  ASSERT_TRUE(board_->Cancel("old").ok());
  absl::StatusOr<int64_t> purged =
      board_->PurgeFinished(absl::Now() + absl::Seconds(1));
  ASSERT_TRUE(purged.ok()) << purged.status();
  EXPECT_EQ(*purged, 1);
  EXPECT_EQ(board_->GetJob("old").status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(board_->GetJob("live").ok());
}

INSTANTIATE_TEST_SUITE_P(
    Backends, JobBoardTest, ::testing::ValuesIn(JobBoardFactories()),
    [](const ::testing::TestParamInfo<JobBoardFactory>& info) {
      return info.param.name;
    });

}  // namespace
}  // namespace transeg::store
