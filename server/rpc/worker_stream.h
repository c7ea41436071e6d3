// File: server/rpc/worker_stream.h
//
// WorkerStreamReactor: the server-streaming side shared by every RPC whose
// responses are computed on a worker thread of the call (Propagate,
// SelectFrames, SegmentLive), as Triton's ResponseQueue serves all its
// streaming handlers. A derived reactor only translates and produces: it
// implements Produce, which runs on the worker (never on a gRPC callback
// thread) and hands each response to Send.
//
// Between the worker and gRPC sits a bounded queue:
//   - Send queues one response and starts its write when none is in
//     flight; responses go out in Send order, one StartWrite at a time.
//   - Back-pressure: at most Options::capacity responses are queued and not
//     yet written (the one being written counts); Send and WaitForRoom block
//     the worker until there is room, so a slow reader slows the work down
//     instead of growing memory.
//   - Cancellation (OnCancel: the client cancels, its deadline passes, the
//     server shuts down; or a write fails: the client went away) wakes a
//     blocked Send or WaitForRoom, which return CANCELLED; cancelled() tells
//     the worker between steps. Responses still queued are dropped.
//   - The end: when Produce returns, the call's CallLimit slot is given back,
//     the responses queued go out, then the call finishes with Produce's
//     status through ToGrpcStatus (CANCELLED, whatever Produce returned,
//     once the call was cancelled). Only this class calls Finish.
//   - OnDone joins the worker (which by then at most returns from its last
//     call into gRPC), or detaches it when gRPC runs OnDone on the worker's
//     own thread inside that Finish, and deletes the reactor.
//
// `Reactor` is grpc::ServerWriteReactor<Response> or
// grpc::ServerBidiReactor<Request, Response>. A bidi reactor keeps its read
// side (StartRead, OnReadDone) and must have no StartRead pending its start
// when Produce returns: Finish may follow at once, and no StartRead may
// follow Finish (a read in flight is ended by Finish with ok = false).
//
// Example:
//   class CountReactor final
//       : public WorkerStreamReactor<grpc::ServerWriteReactor<v1::Pick>> {
//    public:
//     explicit CountReactor(CallLimit::Slot slot)
//         : WorkerStreamReactor(std::move(slot), {.capacity = 2}) {
//       StartWorker();  // Last: the worker reads every member.
//     }
//    private:
//     absl::Status Produce() override {
//       for (int i = 0; i < 10; ++i) {
//         v1::Pick pick;
//         pick.set_rank(i);
//         TRANSEG_RETURN_IF_ERROR(Send(std::move(pick)));
//       }
//       return absl::OkStatus();
//     }
//   };
#ifndef TRANSEG_SERVER_RPC_WORKER_STREAM_H_
#define TRANSEG_SERVER_RPC_WORKER_STREAM_H_

#include <cassert>
#include <cstddef>
#include <deque>
#include <functional>
#include <thread>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/grpcpp.h"
#include "proto/grpc_status.h"
#include "server/ops/call_limit.h"

namespace transeg::server {
namespace worker_stream_internal {

template <typename Reactor>
struct ResponseOf;
template <typename Response>
struct ResponseOf<grpc::ServerWriteReactor<Response>> {
  using type = Response;
};
template <typename Request, typename Response>
struct ResponseOf<grpc::ServerBidiReactor<Request, Response>> {
  using type = Response;
};

}  // namespace worker_stream_internal

template <typename Reactor>
class WorkerStreamReactor : public Reactor {
 public:
  using Response = typename worker_stream_internal::ResponseOf<Reactor>::type;

  struct Options {
    // Responses queued and not yet written, the one being written included,
    // at most (>= 1). 1: each response is queued once the previous one is
    // written.
    size_t capacity = 1;
    // Told every change of the queue's length (+1 per Send, -1 per response
    // written, -n for n dropped), e.g. a queue-depth gauge. Called with the
    // stream's lock held: it must not call into the stream. Default: none.
    std::function<void(int delta)> on_depth = nullptr;
  };

  WorkerStreamReactor(const WorkerStreamReactor&) = delete;
  WorkerStreamReactor& operator=(const WorkerStreamReactor&) = delete;

  void OnWriteDone(bool ok) final {
    bool broke = false;
    {
      absl::MutexLock lock(&queue_mu_);
      queue_.pop_front();
      writing_ = false;
      Depth(-1);
      if (!ok) broke = MarkCancelledLocked();  // The client went away.
    }
    if (broke) OnCancelled();
    Pump();
  }

  void OnCancel() final {
    bool first = false;
    {
      absl::MutexLock lock(&queue_mu_);
      first = MarkCancelledLocked();
    }
    if (first) OnCancelled();
    Pump();
  }

  void OnDone() final {
    // The worker's last act was Pump; it may still be returning from the
    // Finish in it, on its own thread (join: short), or this is that thread
    // (gRPC ran OnDone inline: a join would deadlock).
    assert(worker_.joinable());
    if (worker_.get_id() == std::this_thread::get_id()) {
      worker_.detach();
    } else {
      worker_.join();
    }
    delete this;
  }

 protected:
  // `slot` is the call's place under a server cap (empty for none), given
  // back when Produce returns, before the call finishes, so that a client
  // that has seen the end of one call can start the next at once.
  // REQUIRES: options.capacity >= 1.
  WorkerStreamReactor(CallLimit::Slot slot, Options options)
      : slot_(std::move(slot)), options_(std::move(options)) {
    assert(options_.capacity >= 1);
  }
  // Runs in OnDone, after the worker has returned (or on its thread).
  ~WorkerStreamReactor() override = default;

  // Starts the worker thread, which runs Produce. Call it exactly once, last
  // in the derived class's constructor: the worker may use every member, and
  // the call may end (OnDone, deleting the reactor) any time after.
  void StartWorker() {
    // Work() takes queue_mu_ first, so worker_ is assigned before anything the
    // worker does can reach OnDone.
    absl::MutexLock lock(&queue_mu_);
    worker_ = std::thread([this] { Work(); });
  }

  // The worker's body: computes the responses and hands each to Send. Its
  // status ends the call once the responses sent are written (CANCELLED
  // instead once the call was cancelled). Runs on the worker thread.
  virtual absl::Status Produce() = 0;

  // Worker thread: blocks until a response can be queued without waiting,
  // then returns OK; CANCELLED once the call is cancelled. Only the worker
  // queues, so the room stays until its next Send.
  absl::Status WaitForRoom() {
    absl::MutexLock lock(&queue_mu_);
    return AwaitRoomLocked();
  }

  // Worker thread: queues `response` (after WaitForRoom) and starts its
  // write if none is in flight. `on_write`, when given, runs just before
  // the response is handed to gRPC (StartWrite), on whichever thread does
  // it, without the lock; it is dropped with the response on cancellation.
  // Returns CANCELLED, dropping the response, once the call is cancelled.
  absl::Status Send(Response response, std::function<void()> on_write = {}) {
    {
      absl::MutexLock lock(&queue_mu_);
      absl::Status room = AwaitRoomLocked();
      if (!room.ok()) return room;
      queue_.push_back({std::move(response), std::move(on_write)});
      Depth(+1);
    }
    Pump();
    return absl::OkStatus();
  }

  // Whether the call was cancelled or a write failed. Any thread.
  bool cancelled() const {
    absl::MutexLock lock(&queue_mu_);
    return cancelled_;
  }

  // Called once, when the call is first seen cancelled (OnCancel or a
  // failed write), on that gRPC thread and without the stream's lock: wake
  // any wait of the derived class's own here. Default: nothing.
  virtual void OnCancelled() {}

 private:
  struct Entry {
    Response response;
    std::function<void()> on_write;
  };

  // Whether this made the call cancelled (false when it already was).
  bool MarkCancelledLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(queue_mu_) {
    if (cancelled_) return false;
    cancelled_ = true;
    return true;
  }

  absl::Status AwaitRoomLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(queue_mu_) {
    auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(queue_mu_) {
      return cancelled_ || queue_.size() < options_.capacity;
    };
    queue_mu_.Await(absl::Condition(&room));
    if (cancelled_) return absl::CancelledError("the call was cancelled");
    return absl::OkStatus();
  }

  void Depth(int delta) ABSL_EXCLUSIVE_LOCKS_REQUIRED(queue_mu_) {
    if (options_.on_depth) options_.on_depth(delta);
  }

  void Work() {
    { absl::MutexLock lock(&queue_mu_); }  // StartWorker has assigned worker_.
    absl::Status status = Produce();
    slot_.Reset();  // The work is over: the client may start the next call.
    {
      absl::MutexLock lock(&queue_mu_);
      worker_done_ = true;
      result_ = std::move(status);
    }
    // Nothing of `this` may be touched after Pump: it can end the call.
    Pump();
  }

  // Starts the next write, or finishes the call once the worker is done and
  // nothing is left to send (dropping what is queued once cancelled). Any
  // thread; never with queue_mu_ held. Touches nothing of `this` after Finish.
  void Pump() {
    const Response* next = nullptr;
    std::function<void()> on_write;
    bool finish = false;
    grpc::Status status;
    {
      absl::MutexLock lock(&queue_mu_);
      if (finished_ || writing_) return;
      if (cancelled_ && !queue_.empty()) {  // Nobody will read them.
        Depth(-static_cast<int>(queue_.size()));
        queue_.clear();
      }
      if (!queue_.empty()) {
        writing_ = true;
        // Stays put: only OnWriteDone pops the front, once it is written.
        next = &queue_.front().response;
        on_write = std::move(queue_.front().on_write);
      } else if (worker_done_) {
        finished_ = true;
        finish = true;
        status = ToGrpcStatus(
            cancelled_ ? absl::CancelledError("the call was cancelled")
                       : result_);
      }
    }
    if (next != nullptr) {
      if (on_write) on_write();
      this->StartWrite(next);
    } else if (finish) {
      this->Finish(status);
    }
  }

  // Touched by the worker only (and the destructor).
  CallLimit::Slot slot_;
  const Options options_;

  mutable absl::Mutex queue_mu_;
  // Responses waiting to be sent; the front one is being written when
  // writing_ is set.
  std::deque<Entry> queue_ ABSL_GUARDED_BY(queue_mu_);
  bool writing_ ABSL_GUARDED_BY(queue_mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(queue_mu_) = false;
  bool worker_done_ ABSL_GUARDED_BY(queue_mu_) = false;
  bool finished_ ABSL_GUARDED_BY(queue_mu_) = false;
  absl::Status result_ ABSL_GUARDED_BY(queue_mu_);

  std::thread worker_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_WORKER_STREAM_H_
