#include "server/jobs/job_runner.h"

#include <atomic>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "gtest/gtest.h"

namespace transeg::server {
namespace {

JobRunnerOptions Options(const std::string& replica) {
  JobRunnerOptions options;
  options.replica_id = replica;
  options.workers = 2;
  options.lease = absl::Milliseconds(300);
  options.poll_interval = absl::Milliseconds(20);
  return options;
}

// A handler emitting `events` events "<i>", `pause` apart, stopping when
// told to.
JobHandler Counting(int events, absl::Duration pause,
                    std::atomic<int>* runs = nullptr) {
  return [=](JobContext& context) -> absl::Status {
    if (runs) runs->fetch_add(1);
    for (int i = 0; i < events; ++i) {
      if (context.stopped()) return context.stop_status();
      absl::SleepFor(pause);
      if (absl::Status s = context.Emit(absl::StrCat(i)); !s.ok()) return s;
    }
    return absl::OkStatus();
  };
}

// Follows job `id` to its end; returns its status and fills `events`.
absl::Status Follow(const store::JobBoard& board, const std::string& id,
                    std::vector<std::string>* events) {
  return FollowJob(
      board, id, 0,
      [events](const store::JobEvent& event) {
        EXPECT_EQ(event.seq, static_cast<int64_t>(events->size()));
        events->push_back(event.payload);
        return absl::OkStatus();
      },
      [] { return false; });
}

TEST(JobRunnerTest, RunsASubmittedJobAndFollowersSeeEveryEvent) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  JobRunner runner(board.get(), Options("a"),
                   {{"count", Counting(5, absl::Milliseconds(5))}});
  runner.Start();
  ASSERT_TRUE(board->Submit("j1", "count", "").ok());
  runner.Wake();
  std::vector<std::string> events;
  EXPECT_TRUE(Follow(*board, "j1", &events).ok());
  EXPECT_EQ(events, (std::vector<std::string>{"0", "1", "2", "3", "4"}));
  EXPECT_EQ(board->GetJob("j1")->owner, "a");
  EXPECT_EQ(board->GetJob("j1")->state, store::JobState::kSucceeded);
}

TEST(JobRunnerTest, FailureAndUnknownKindEndTheJob) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  JobRunner runner(board.get(), Options("a"),
                   {{"fail", [](JobContext&) {
                       return absl::NotFoundError("no model x");
                     }}});
  runner.Start();
  ASSERT_TRUE(board->Submit("f", "fail", "").ok());
  std::vector<std::string> events;
  absl::Status status = Follow(*board, "f", &events);
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(status.message(), "no model x");
  // A kind no runner serves is never claimed: it stays queued.
  ASSERT_TRUE(board->Submit("other", "select", "").ok());
  absl::SleepFor(absl::Milliseconds(100));
  EXPECT_EQ(board->GetJob("other")->state, store::JobState::kQueued);
}

// Two replicas over one board share the queued jobs.
TEST(JobRunnerTest, JobsSpreadOverReplicas) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  JobRunner a(board.get(), Options("a"),
              {{"count", Counting(4, absl::Milliseconds(25))}});
  JobRunner b(board.get(), Options("b"),
              {{"count", Counting(4, absl::Milliseconds(25))}});
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(board->Submit(absl::StrCat("j", i), "count", "").ok());
  }
  a.Start();
  b.Start();
  std::set<std::string> owners;
  for (int i = 0; i < 8; ++i) {
    std::vector<std::string> events;
    ASSERT_TRUE(Follow(*board, absl::StrCat("j", i), &events).ok());
    EXPECT_EQ(events.size(), 4u);
    owners.insert(board->GetJob(absl::StrCat("j", i))->owner);
  }
  EXPECT_EQ(owners, (std::set<std::string>{"a", "b"}));
}

// A replica that died (claimed, emitted, then stopped renewing) leaves its
// job to another once the lease ran out; the follower sees every event
// exactly once, the first attempt's included.
TEST(JobRunnerTest, DeadReplicasJobIsTakenOver) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  ASSERT_TRUE(board->Submit("t", "count", "").ok());
  ASSERT_TRUE(board->ClaimNext("dead", {"count"}, absl::Milliseconds(200))
                  ->has_value());
  ASSERT_TRUE(board->AppendEvent("t", "dead", 0, "0").ok());
  ASSERT_TRUE(board->AppendEvent("t", "dead", 1, "1").ok());
  std::atomic<int> runs{0};
  JobRunner b(board.get(), Options("b"),
              {{"count", Counting(4, absl::Milliseconds(5), &runs)}});
  b.Start();
  std::vector<std::string> events;
  EXPECT_TRUE(Follow(*board, "t", &events).ok());
  EXPECT_EQ(events, (std::vector<std::string>{"0", "1", "2", "3"}));
  EXPECT_EQ(runs.load(), 1);
  absl::StatusOr<store::JobRecord> job = board->GetJob("t");
  EXPECT_EQ(job->owner, "b");
  EXPECT_EQ(job->attempts, 2);
}

TEST(JobRunnerTest, CancelStopsTheHandler) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  JobRunner runner(board.get(), Options("a"),
                   {{"count", Counting(1000, absl::Milliseconds(10))}});
  runner.Start();
  ASSERT_TRUE(board->Submit("c", "count", "").ok());
  std::thread canceller([&] {
    absl::SleepFor(absl::Milliseconds(100));
    ASSERT_TRUE(board->Cancel("c").ok());
  });
  std::vector<std::string> events;
  const absl::Status status = Follow(*board, "c", &events);
  canceller.join();
  EXPECT_EQ(status.code(), absl::StatusCode::kCancelled);
  EXPECT_LT(events.size(), 1000u);
  EXPECT_EQ(board->GetJob("c")->state, store::JobState::kCancelled);
}

// A replica shutting down hands its running job back at once: another
// replica finishes it without waiting for the lease.
TEST(JobRunnerTest, StopHandsRunningJobsBack) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  JobRunnerOptions slow_lease = Options("a");
  slow_lease.lease = absl::Seconds(60);
  auto a = std::make_unique<JobRunner>(
      board.get(), slow_lease,
      std::map<std::string, JobHandler>{
          {"count", Counting(50, absl::Milliseconds(10))}});
  a->Start();
  ASSERT_TRUE(board->Submit("s", "count", "").ok());
  while (board->GetJob("s")->event_count < 3)
    absl::SleepFor(absl::Milliseconds(5));
  a->Stop();
  EXPECT_EQ(board->GetJob("s")->state, store::JobState::kRunning);
  // b's own lease is short, but it must not matter: a's job is claimable
  // at once.
  JobRunner b(board.get(), Options("b"),
              {{"count", Counting(50, absl::Milliseconds(1))}});
  const absl::Time start = absl::Now();
  b.Start();
  std::vector<std::string> events;
  EXPECT_TRUE(Follow(*board, "s", &events).ok());
  EXPECT_LT(absl::Now() - start, absl::Seconds(30));
  EXPECT_EQ(events.size(), 50u);
  EXPECT_EQ(board->GetJob("s")->owner, "b");
}

TEST(JobRunnerTest, PurgesJobsFinishedLongerAgoThanTheRetention) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  ASSERT_TRUE(board->Submit("old", "count", "").ok());
  ASSERT_TRUE(board->Cancel("old").ok());
  JobRunnerOptions options = Options("a");
  options.retention = absl::Milliseconds(100);
  JobRunner runner(board.get(), options,
                   {{"count", Counting(1, absl::Milliseconds(1))}});
  runner.Start();
  ASSERT_TRUE(board->Submit("fresh", "count", "").ok());
  std::vector<std::string> events;
  ASSERT_TRUE(Follow(*board, "fresh", &events).ok());
  for (int i = 0; i < 200 && board->GetJob("old").ok(); ++i) {
    absl::SleepFor(absl::Milliseconds(10));
  }
  EXPECT_EQ(board->GetJob("old").status().code(), absl::StatusCode::kNotFound);
}

TEST(JobRunnerTest, FollowerCancelledReturnsCancelled) {
  std::unique_ptr<store::JobBoard> board = store::NewMemoryJobBoard();
  ASSERT_TRUE(board->Submit("q", "count", "").ok());
  std::atomic<bool> cancelled{false};
  std::thread canceller([&] {
    absl::SleepFor(absl::Milliseconds(50));
    cancelled = true;
  });
  const absl::Status status = FollowJob(
      *board, "q", 0, [](const store::JobEvent&) { return absl::OkStatus(); },
      [&] { return cancelled.load(); }, absl::Milliseconds(10));
  canceller.join();
  EXPECT_EQ(status.code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(FollowJob(
                *board, "nope", 0,
                [](const store::JobEvent&) { return absl::OkStatus(); },
                [] { return false; })
                .code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace transeg::server
