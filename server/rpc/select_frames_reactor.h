// File: server/rpc/select_frames_reactor.h
//
// The reactor of one SelectFrames call. A worker thread it owns runs the
// selection (server/jobs/frame_selection.h: decoding, descriptors, students,
// sampling — never on a gRPC callback thread), stores the round's picks
// durably (Store::PutPicks) and only then streams them, one StartWrite at a
// time, each written after the previous one completed; with include_images
// it reads a frame's bytes just before its write. Cancellation (OnCancel or
// a failed write) stops the worker between frames and ends the call
// CANCELLED. The worker is joined in OnDone.
#ifndef TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_
#define TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_

#include <atomic>
#include <chrono>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "core/store/store.h"
#include "server/ops/call_limit.h"
#include "server/jobs/frame_selection.h"
#include "server/models/model_directory.h"
#include "server/ops/telemetry.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class SelectFramesReactor final : public grpc::ServerWriteReactor<v1::Pick> {
 public:
  // Starts the worker. Deletes itself when done, giving `slot` back then.
  // `store` and `metrics` are not owned and outlive the call; `models` is
  // the snapshot the call works on, kept until it ends.
  SelectFramesReactor(CallLimit::Slot slot, store::Store* store,
                      std::shared_ptr<const ServedModels> models,
                      ServerMetrics* metrics,
                      grpc::CallbackServerContext* context,
                      const v1::SelectRequest& request);

  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

 private:
  // The worker's body: select, store, stream, Finish.
  void Run();
  // Writes every pick, waiting for each write to complete.
  absl::Status Stream(const FrameSelection& selection);
  bool Cancelled() const;

  // The call's place under the server's batch-call cap; the worker
  // gives it back before the call finishes.
  CallLimit::Slot slot_;
  store::Store* const store_;
  // The snapshot the call started with (server/models/model_catalog.h).
  const std::shared_ptr<const ServedModels> models_;
  ServerMetrics* const metrics_;
  grpc::CallbackServerContext* const context_;
  const v1::SelectRequest request_;
  std::atomic<bool> cancelled_{false};

  absl::Mutex mu_;
  // Set by OnWriteDone for the outstanding write.
  bool write_done_ ABSL_GUARDED_BY(mu_) = false;
  bool write_ok_ ABSL_GUARDED_BY(mu_) = false;

  v1::Pick pick_;
  std::thread worker_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SELECT_FRAMES_REACTOR_H_
