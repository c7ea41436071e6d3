// File: server/rpc/select_frames_reactor.h
//
// The reactor of one SelectFrames call. Its worker thread runs the
// selection (server/jobs/frame_selection.h: decoding, descriptors,
// students, sampling — never on a gRPC callback thread), stores the
// round's picks durably (Store::PutPicks) and only then streams them
// through the call's queue (server/rpc/worker_stream.h) of one: each pick
// is built once the previous one is written, so with include_images a
// frame's bytes are read just before its write. Cancellation (OnCancel or a
// failed write) stops the worker between frames and ends the call
// CANCELLED.
#ifndef TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_
#define TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_

#include <memory>

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/models/model_directory.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/worker_stream.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class SelectFramesReactor final
    : public WorkerStreamReactor<grpc::ServerWriteReactor<v1::Pick>> {
 public:
  // Starts the worker. Deletes itself when done, giving `slot` back when
  // the work is over. `store` and `metrics` are not owned and outlive the
  // call; `models` is the snapshot the call works on, kept until it ends.
  SelectFramesReactor(CallLimit::Slot slot, store::Store* store,
                      std::shared_ptr<const ServedModels> models,
                      ServerMetrics* metrics, const v1::SelectRequest& request);

 private:
  // Selects, stores, then sends every pick.
  absl::Status Produce() override;

  store::Store* const store_;
  // The snapshot the call started with (server/models/model_catalog.h).
  const std::shared_ptr<const ServedModels> models_;
  ServerMetrics* const metrics_;
  const v1::SelectRequest request_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_
