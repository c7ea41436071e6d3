// File: server/rpc/propagate_reactor.h
//
// The reactor of one Propagate call. Its worker thread (never a gRPC
// callback thread) resolves the request against the store
// (server/jobs/stored_propagation.h), then runs core/propagation's
// PropagateSequence over the stored frames from their annotation masks.
// Each frame's label map is stored as the frame's prediction mask (durable)
// before its FrameSegmentation is sent through the call's bounded queue
// (server/rpc/worker_stream.h, kQueueCapacity): when the queue is full the
// worker waits, before it computes the next frame, so a slow client slows
// the work down instead of growing memory.
//
// Cancellation (the client cancels, its deadline passes, the server shuts
// down) wakes the worker, which stops before its next frame; the call then
// ends CANCELLED. The predictions it stored stay.
//
// Concurrent calls on one sequence each replace its predictions frame by
// frame; the latest write of a frame wins.
#ifndef TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_
#define TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_

#include <memory>

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/models/model_directory.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/worker_stream.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class PropagateReactor final
    : public WorkerStreamReactor<
          grpc::ServerWriteReactor<v1::FrameSegmentation>> {
 public:
  // Results computed ahead of the client: at most this many wait to be
  // sent, the one being written included.
  static constexpr size_t kQueueCapacity = 2;

  // Starts the worker. `store` and `metrics` are not owned and must
  // outlive the call; `models` is the snapshot the call works on, kept
  // until it ends. Deletes itself when done, giving `slot` back when the
  // work is over.
  PropagateReactor(CallLimit::Slot slot, store::Store* store,
                   std::shared_ptr<const ServedModels> models,
                   ServerMetrics* metrics, const v1::PropagateRequest& request);

 private:
  class Sink;

  // Resolves the request and propagates, storing and sending each frame.
  absl::Status Produce() override;

  store::Store* const store_;
  // The snapshot the call started with (server/models/model_catalog.h).
  const std::shared_ptr<const ServedModels> models_;
  ServerMetrics* const metrics_;
  const v1::PropagateRequest request_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_PROPAGATE_REACTOR_H_
