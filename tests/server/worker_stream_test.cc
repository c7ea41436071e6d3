// File: tests/server/worker_stream_test.cc
//
// WorkerStreamReactor (server/rpc/worker_stream.h) on a real gRPC server:
// a scripted server-streaming reactor behind Propagate's signature and an
// echoing bidi reactor behind SegmentLive's, both over the template alone.
#include "server/rpc/worker_stream.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "gtest/gtest.h"
#include "server/ops/call_limit.h"
#include "tests/server/server_fixture.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

using Clock = std::chrono::steady_clock;

// What the test sees of the reactors, from any thread.
struct Probe {
  std::atomic<int> started{0};
  std::atomic<int> destroyed{0};
  // Sends that returned OK, and those that returned CANCELLED.
  std::atomic<int> sent{0};
  std::atomic<int> send_cancelled{0};
  // The queue's length (on_depth) and the largest it reached.
  std::atomic<int> depth{0};
  std::atomic<int> max_depth{0};

  void Depth(int delta) {
    const int now = depth.fetch_add(delta) + delta;
    int seen = max_depth.load();
    while (now > seen && !max_depth.compare_exchange_weak(seen, now)) {
    }
  }

  // Waits until every reactor started is destroyed (OnDone ran).
  bool AllDone(absl::Duration timeout = absl::Seconds(10)) const {
    const absl::Time end = absl::Now() + timeout;
    while (destroyed.load() != started.load()) {
      if (absl::Now() > end) return false;
      absl::SleepFor(absl::Milliseconds(5));
    }
    return true;
  }

  // Waits until `sent` has not moved for `quiet`: the worker is blocked.
  int SettledSends(absl::Duration quiet = absl::Milliseconds(300)) const {
    int last = -1;
    while (sent.load() != last) {
      last = sent.load();
      absl::SleepFor(quiet);
    }
    return last;
  }
};

// A Propagate request read as a script: `topk` responses of
// `neighborhood` payload bytes each (index = position) through a queue of
// `short_side` (0: 1), then Produce returns OK, or NOT_FOUND naming
// `sequence_id` when it is set.
v1::PropagateRequest Script(int responses, int capacity, int payload = 0,
                            const std::string& fail = "") {
  v1::PropagateRequest request;
  request.set_topk(responses);
  request.set_short_side(capacity);
  request.set_neighborhood(payload);
  request.set_sequence_id(fail);
  return request;
}

class ScriptedReactor final
    : public WorkerStreamReactor<
          grpc::ServerWriteReactor<v1::FrameSegmentation>> {
 public:
  ScriptedReactor(CallLimit::Slot slot, const v1::PropagateRequest& script,
                  Probe* probe)
      : WorkerStreamReactor(
            std::move(slot),
            {.capacity = static_cast<size_t>(std::max(1, script.short_side())),
             .on_depth = [probe](int delta) { probe->Depth(delta); }}),
        script_(script),
        probe_(probe) {
    probe_->started.fetch_add(1);
    StartWorker();
  }
  ~ScriptedReactor() override { probe_->destroyed.fetch_add(1); }

 private:
  absl::Status Produce() override {
    for (int i = 0; i < script_.topk(); ++i) {
      v1::FrameSegmentation response;
      response.set_index(i);
      response.mutable_labels()->set_png(
          std::string(script_.neighborhood(), 'x'));
      absl::Status sent = Send(std::move(response));
      if (!sent.ok()) {
        EXPECT_EQ(sent.code(), absl::StatusCode::kCancelled);
        EXPECT_TRUE(cancelled());
        probe_->send_cancelled.fetch_add(1);
        return sent;
      }
      probe_->sent.fetch_add(1);
    }
    if (!script_.sequence_id().empty()) {
      return absl::NotFoundError(script_.sequence_id());
    }
    return absl::OkStatus();
  }

  const v1::PropagateRequest script_;
  Probe* const probe_;
};

// Echoes every LiveFrame's index as a FrameSegmentation, in order, from
// the worker; a negative index ends the call INVALID_ARGUMENT after the
// replies before it, the client's half-close ends it OK, kStopReading
// stops the reads. Its read side is
// unbounded, and its worker waits on its own lock for frames: OnCancelled
// must wake it.
constexpr int64_t kStopReading = 1000;

class EchoReactor final
    : public WorkerStreamReactor<
          grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>> {
 public:
  explicit EchoReactor(Probe* probe)
      : WorkerStreamReactor(CallLimit::Slot(), {.capacity = 2}), probe_(probe) {
    probe_->started.fetch_add(1);
    StartRead(&incoming_);  // Before the worker: nothing can end the call.
    StartWorker();
  }
  ~EchoReactor() override { probe_->destroyed.fetch_add(1); }

  void OnReadDone(bool ok) override {
    {
      absl::MutexLock lock(&mu_);
      if (!ok) {  // Half-close, or the call ended.
        reads_over_ = true;
        return;
      }
      // kStopReading: no more reads, so that only OnCancelled can wake a
      // worker waiting for frames.
      if (incoming_.frame().index() == kStopReading) return;
      frames_.push_back(incoming_.frame().index());
      if (ending_) return;
      starting_read_ = true;
    }
    StartRead(&incoming_);
    absl::MutexLock lock(&mu_);
    starting_read_ = false;
  }

 private:
  absl::Status Produce() override {
    absl::Status status = Echo();
    // No StartRead may follow Finish, which may come as soon as this
    // returns: wait for one being started (a read in flight is ended by
    // Finish).
    absl::MutexLock lock(&mu_);
    ending_ = true;
    mu_.Await(absl::Condition(
        +[](bool* starting) { return !*starting; }, &starting_read_));
    return status;
  }

  absl::Status Echo() {
    for (;;) {
      int64_t index = 0;
      {
        absl::MutexLock lock(&mu_);
        auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
          return broken_ || reads_over_ || !frames_.empty();
        };
        mu_.Await(absl::Condition(&ready));
        if (broken_) return absl::CancelledError("woken by OnCancelled");
        if (frames_.empty()) return absl::OkStatus();
        index = frames_.front();
        frames_.pop_front();
      }
      if (index < 0) return absl::InvalidArgumentError("negative index");
      v1::FrameSegmentation reply;
      reply.set_index(index);
      absl::Status sent = Send(std::move(reply));
      if (!sent.ok()) return sent;
      probe_->sent.fetch_add(1);
    }
  }

  void OnCancelled() override {
    absl::MutexLock lock(&mu_);
    broken_ = true;
  }

  Probe* const probe_;
  absl::Mutex mu_;
  std::deque<int64_t> frames_ ABSL_GUARDED_BY(mu_);
  bool starting_read_ ABSL_GUARDED_BY(mu_) = false;
  bool reads_over_ ABSL_GUARDED_BY(mu_) = false;
  bool ending_ ABSL_GUARDED_BY(mu_) = false;
  bool broken_ ABSL_GUARDED_BY(mu_) = false;
  v1::LiveFrame incoming_;
};

class ScriptedService final : public v1::SegmentationService::CallbackService {
 public:
  ScriptedService(Probe* probe, CallLimit* limit)
      : probe_(probe), limit_(limit) {}

  grpc::ServerWriteReactor<v1::FrameSegmentation>* Propagate(
      grpc::CallbackServerContext* /*context*/,
      const v1::PropagateRequest* request) override {
    absl::StatusOr<CallLimit::Slot> slot = limit_->Acquire();
    EXPECT_TRUE(slot.ok()) << slot.status();
    return new ScriptedReactor(slot.ok() ? *std::move(slot) : CallLimit::Slot(),
                               *request, probe_);
  }

  grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>* SegmentLive(
      grpc::CallbackServerContext* /*context*/) override {
    return new EchoReactor(probe_);
  }

 private:
  Probe* const probe_;
  CallLimit* const limit_;
};

class WorkerStreamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    alone_ = ServeAlone(&service_);
    ASSERT_NE(alone_.server, nullptr);
    stub_ = v1::SegmentationService::NewStub(alone_.channel);
  }

  void TearDown() override {
    if (alone_.server != nullptr) {
      alone_.server->Shutdown(std::chrono::system_clock::now() +
                              std::chrono::seconds(5));
      alone_.server->Wait();
    }
    EXPECT_TRUE(probe_.AllDone()) << probe_.started << " reactors started, "
                                  << probe_.destroyed << " destroyed";
  }

  // Reads the whole call; the indices read land in `indices`.
  grpc::Status ReadAll(const v1::PropagateRequest& request,
                       std::vector<int64_t>* indices) {
    grpc::ClientContext context;
    auto reader = stub_->Propagate(&context, request);
    v1::FrameSegmentation message;
    while (reader->Read(&message)) indices->push_back(message.index());
    return reader->Finish();
  }

  Probe probe_;
  CallLimit limit_{"scripted calls", "--none", 0};
  ScriptedService service_{&probe_, &limit_};
  StandaloneServer alone_;
  std::unique_ptr<v1::SegmentationService::Stub> stub_;
};

std::vector<int64_t> Iota(int n) {
  std::vector<int64_t> out(n);
  for (int i = 0; i < n; ++i) out[i] = i;
  return out;
}

TEST_F(WorkerStreamTest, KeepsTheOrderAndEndsOk) {
  for (int capacity : {1, 2, 5}) {
    std::vector<int64_t> indices;
    const grpc::Status status = ReadAll(Script(50, capacity), &indices);
    EXPECT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(indices, Iota(50)) << "capacity " << capacity;
  }
  EXPECT_LE(probe_.max_depth.load(), 5);
  EXPECT_TRUE(probe_.AllDone());
  EXPECT_EQ(probe_.depth.load(), 0);
}

TEST_F(WorkerStreamTest, FinalStatusFollowsTheResponsesSent) {
  std::vector<int64_t> indices;
  grpc::Status status = ReadAll(Script(3, 2, 0, "no such thing"), &indices);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(status.error_message(), "no such thing");
  EXPECT_EQ(indices, Iota(3));

  // Nothing sent: the status alone (Produce may end before gRPC has the
  // reactor back from the handler).
  indices.clear();
  status = ReadAll(Script(0, 1, 0, "at once"), &indices);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_TRUE(indices.empty());
  EXPECT_TRUE(probe_.AllDone());
}

TEST_F(WorkerStreamTest, TheSlotIsBackBeforeTheClientSeesTheEnd) {
  CallLimit one("scripted calls", "--none", 1);
  ScriptedService service(&probe_, &one);
  StandaloneServer alone = ServeAlone(&service);
  ASSERT_NE(alone.server, nullptr);
  auto stub = v1::SegmentationService::NewStub(alone.channel);
  for (int call = 0; call < 5; ++call) {
    grpc::ClientContext context;
    auto reader = stub->Propagate(&context, Script(4, 1));
    v1::FrameSegmentation message;
    while (reader->Read(&message)) {
    }
    ASSERT_TRUE(reader->Finish().ok());
    // The next call would be refused (and fail the service's EXPECT) if
    // the slot were given back after the status.
    EXPECT_EQ(one.in_use(), 0) << "call " << call;
  }
  alone.server->Shutdown();
  alone.server->Wait();
}

// A client that reads nothing: the worker stops at the bound, and goes on
// when the client reads.
TEST_F(WorkerStreamTest, AFullQueueBlocksTheWorker) {
  constexpr int kResponses = 64;
  constexpr int kPayload = 1 << 20;  // Beyond the transport's buffers.
  grpc::ClientContext context;
  auto reader = stub_->Propagate(&context, Script(kResponses, 2, kPayload));
  v1::FrameSegmentation message;
  ASSERT_TRUE(reader->Read(&message));
  const int blocked_at = probe_.SettledSends();
  EXPECT_LT(blocked_at, kResponses);
  EXPECT_LE(probe_.max_depth.load(), 2);
  std::vector<int64_t> indices = {message.index()};
  while (reader->Read(&message)) {
    EXPECT_EQ(message.labels().png().size(), static_cast<size_t>(kPayload));
    indices.push_back(message.index());
  }
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(indices, Iota(kResponses));
  EXPECT_LE(probe_.max_depth.load(), 2);
  std::printf("worker blocked after %d of %d sends of 1 MiB\n", blocked_at,
              kResponses);
}

TEST_F(WorkerStreamTest, CancelMidStreamUnblocksTheWorker) {
  grpc::ClientContext context;
  auto reader = stub_->Propagate(&context, Script(1000, 2, 1 << 20));
  v1::FrameSegmentation message;
  ASSERT_TRUE(reader->Read(&message));
  ASSERT_TRUE(reader->Read(&message));
  EXPECT_LT(probe_.SettledSends(), 1000);  // Blocked in Send.
  const auto start = Clock::now();
  context.TryCancel();
  while (reader->Read(&message)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_TRUE(probe_.AllDone());
  EXPECT_EQ(probe_.send_cancelled.load(), 1);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - start).count(), 5.0);
  EXPECT_EQ(probe_.depth.load(), 0);  // What was queued was dropped.
}

TEST_F(WorkerStreamTest, ADeadlineCancelsABlockedWorker) {
  grpc::ClientContext context;
  // Long enough for a loaded machine to start the call before it expires
  // (a call that expires before its reactor exists tests nothing).
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(3));
  auto reader = stub_->Propagate(&context, Script(1000, 1, 1 << 20));
  // Reads nothing. The reactor must exist before AllDone means anything:
  // 0 started equals 0 destroyed.
  const absl::Time end = absl::Now() + absl::Seconds(3);
  while (probe_.started.load() == 0 && absl::Now() < end) {
    absl::SleepFor(absl::Milliseconds(5));
  }
  ASSERT_EQ(probe_.started.load(), 1) << "the call never reached the server";
  // The client's Finish sees its own deadline, maybe before the server's
  // worker has seen the cancellation: wait for the reactor's end after it.
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_TRUE(probe_.AllDone());
  EXPECT_EQ(probe_.send_cancelled.load(), 1);
  EXPECT_LT(probe_.sent.load(), 1000);
}

TEST_F(WorkerStreamTest, ShutdownCancelsBlockedWorkers) {
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::FrameSegmentation>>>
      readers;
  for (int call = 0; call < 4; ++call) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    readers.push_back(
        stub_->Propagate(contexts.back().get(), Script(1000, 2, 1 << 20)));
    v1::FrameSegmentation message;
    ASSERT_TRUE(readers.back()->Read(&message));
  }
  probe_.SettledSends();
  alone_.server->Shutdown(std::chrono::system_clock::now() +
                          std::chrono::milliseconds(200));
  alone_.server->Wait();
  alone_.server.reset();
  EXPECT_TRUE(probe_.AllDone(absl::Seconds(1)));
  EXPECT_EQ(probe_.send_cancelled.load(), 4);
  for (auto& reader : readers) {
    v1::FrameSegmentation message;
    while (reader->Read(&message)) {
    }
    EXPECT_FALSE(reader->Finish().ok());
  }
}

// Many calls at once, each cancelled at a random point or read to its end:
// every reactor is deleted exactly once (run it under tests/sanitizers to
// catch a use after free).
TEST_F(WorkerStreamTest, ManyCallsCancelledAtRandomPoints) {
  constexpr int kThreads = 4;
  constexpr int kCallsPerThread = 40;
  std::atomic<int> failures{0};
  // Calls cancelled before they start may never reach the service.
  std::atomic<int> cancelled_at_once{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      std::mt19937 rng(17 + t);
      for (int call = 0; call < kCallsPerThread; ++call) {
        const int responses = std::uniform_int_distribution<int>(0, 30)(rng);
        const int capacity = std::uniform_int_distribution<int>(1, 3)(rng);
        const bool fail = rng() % 3 == 0;
        const int cancel_after =
            rng() % 2 == 0 ? -1
                           : std::uniform_int_distribution<int>(0, 30)(rng);
        grpc::ClientContext context;
        auto reader = stub_->Propagate(
            &context, Script(responses, capacity, 1000, fail ? "failed" : ""));
        if (cancel_after == 0) {
          context.TryCancel();
          cancelled_at_once.fetch_add(1);
        }
        v1::FrameSegmentation message;
        int read = 0;
        while (reader->Read(&message)) {
          if (message.index() != read) failures.fetch_add(1);
          if (++read == cancel_after) context.TryCancel();
        }
        const grpc::StatusCode code = reader->Finish().error_code();
        const grpc::StatusCode scripted =
            fail ? grpc::StatusCode::NOT_FOUND : grpc::StatusCode::OK;
        if (cancel_after >= 0 && cancel_after <= responses) {
          // The call may have ended before the cancellation reached it.
          if (code != grpc::StatusCode::CANCELLED && code != scripted) {
            failures.fetch_add(1);
          }
        } else if (code != scripted || read != responses) {
          failures.fetch_add(1);
        }
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_TRUE(probe_.AllDone());
  EXPECT_GE(probe_.started.load(),
            kThreads * kCallsPerThread - cancelled_at_once.load());
  EXPECT_EQ(probe_.depth.load(), 0);
}

TEST_F(WorkerStreamTest, BidiEchoesInOrderAndEndsOkOnHalfClose) {
  grpc::ClientContext context;
  auto stream = stub_->SegmentLive(&context);
  for (int i = 0; i < 20; ++i) {
    v1::LiveFrame frame;
    frame.mutable_frame()->set_index(i);
    ASSERT_TRUE(stream->Write(frame));
  }
  ASSERT_TRUE(stream->WritesDone());
  std::vector<int64_t> indices;
  v1::FrameSegmentation reply;
  while (stream->Read(&reply)) indices.push_back(reply.index());
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(indices, Iota(20));
}

TEST_F(WorkerStreamTest, BidiErrorEndsTheCallAfterTheRepliesBeforeIt) {
  grpc::ClientContext context;
  auto stream = stub_->SegmentLive(&context);
  for (int i : {0, 1, 2, -1, 4}) {
    v1::LiveFrame frame;
    frame.mutable_frame()->set_index(i);
    stream->Write(frame);  // The last ones may meet the end of the call.
  }
  std::vector<int64_t> indices;
  v1::FrameSegmentation reply;
  while (stream->Read(&reply)) indices.push_back(reply.index());
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(status.error_message(), "negative index");
  EXPECT_EQ(indices, Iota(3));
}

// The worker waits for frames on the reactor's own lock: OnCancelled is
// what wakes it.
TEST_F(WorkerStreamTest, BidiCancelWakesAWorkerWaitingForFrames) {
  grpc::ClientContext context;
  auto stream = stub_->SegmentLive(&context);
  v1::LiveFrame frame;
  frame.mutable_frame()->set_index(7);
  ASSERT_TRUE(stream->Write(frame));
  v1::FrameSegmentation reply;
  ASSERT_TRUE(stream->Read(&reply));
  EXPECT_EQ(reply.index(), 7);
  frame.mutable_frame()->set_index(kStopReading);
  ASSERT_TRUE(stream->Write(frame));
  absl::SleepFor(absl::Milliseconds(200));  // No read in flight now.
  context.TryCancel();
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_TRUE(probe_.AllDone());
}

}  // namespace
}  // namespace transeg::server
