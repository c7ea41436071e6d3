// File: server/rpc/get_frames_reactor.h
//
// The reactor of one GetFrames call: streams the selected frames in index
// order, reading each frame's bytes only when the previous write is done (one
// frame in memory at a time, flow-controlled by the client). Stops when the
// client cancels.
#ifndef TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_
#define TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_

#include <vector>

#include "core/store/store.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class GetFramesReactor final : public grpc::ServerWriteReactor<v1::Frame> {
 public:
  // Resolves the request and starts writing. Deletes itself when done.
  GetFramesReactor(store::Store* store, grpc::CallbackServerContext* context,
                   const v1::GetFramesRequest& request);

  void OnWriteDone(bool ok) override;
  void OnDone() override { delete this; }

 private:
  // The records the request selects, in index order.
  absl::StatusOr<std::vector<store::FrameRecord>> Resolve(
      const v1::GetFramesRequest& request);
  // Writes records_[next_] or finishes the call.
  void WriteNext();

  store::Store* const store_;
  grpc::CallbackServerContext* const context_;
  const bool metadata_only_;
  std::vector<store::FrameRecord> records_;
  size_t next_ = 0;
  v1::Frame frame_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_
