// File: server/rpc/propagate_reactor.h
//
// The reactor of one Propagate call. A worker thread (never a gRPC callback
// thread) resolves the request against the store, then runs
// core/propagation's PropagateSequence over the stored frames from their
// annotation masks. Each frame's label map is stored as the frame's
// prediction mask (durable) before its FrameSegmentation enters a small
// bounded queue; the reactor writes the queue one StartWrite at a time. When
// the queue is full the worker waits, so a slow client slows the work down
// instead of growing memory.
//
// Cancellation (the client cancels, its deadline passes, the server shuts
// down) wakes the worker, which stops before its next frame; the call then
// ends CANCELLED. The predictions it stored stay.
//
// Concurrent calls on one sequence each replace its predictions frame by
// frame; the latest write of a frame wins.
#ifndef TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_
#define TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_

#include <deque>
#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "core/store/store.h"
#include "server/ops/call_limit.h"
#include "server/models/model_directory.h"
#include "server/ops/telemetry.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class PropagateReactor final
    : public grpc::ServerWriteReactor<v1::FrameSegmentation> {
 public:
  // Results computed ahead of the client: at most this many wait to be sent.
  static constexpr size_t kQueueCapacity = 2;

  // Starts the worker. `store` and `metrics` are not owned and must
  // outlive the call; `models` is the snapshot the call works on, kept
  // until it ends. Deletes itself when done, giving `slot` back then.
  PropagateReactor(CallLimit::Slot slot, store::Store* store,
                   std::shared_ptr<const ServedModels> models,
                   ServerMetrics* metrics, const v1::PropagateRequest& request);

  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

 private:
  class Sink;

  // The worker thread's body: Run, then the call's end.
  void Work();
  // Resolves the request and propagates, handing results to Enqueue.
  absl::Status Run();
  // Waits until the queue has room; CANCELLED once the call is cancelled.
  absl::Status WaitForRoom();
  // Queues one result (after WaitForRoom) and starts its write if idle.
  absl::Status Enqueue(std::unique_ptr<v1::FrameSegmentation> message);
  // Starts the next write, or finishes the call once the worker is done and
  // nothing is left to send. Called without mu_ held.
  void Pump();

  // The call's place under the server's batch-call cap; the worker
  // gives it back before the call finishes.
  CallLimit::Slot slot_;
  store::Store* const store_;
  // The snapshot the call started with (server/models/model_catalog.h).
  const std::shared_ptr<const ServedModels> models_;
  ServerMetrics* const metrics_;
  const v1::PropagateRequest request_;

  absl::Mutex mu_;
  // Results waiting to be sent; the front one is being written when
  // writing_ is set.
  std::deque<std::unique_ptr<v1::FrameSegmentation>> queue_
      ABSL_GUARDED_BY(mu_);
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool worker_done_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status result_ ABSL_GUARDED_BY(mu_);

  std::thread worker_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_
