// File: server/rpc/get_frames_reactor.h
//
// The reactor of one GetFrames call: streams the selected frames in index
// order, reading each frame's bytes only when the previous write is done (one
// frame in memory at a time, flow-controlled by the client;
// server/rpc/stored_stream.h). Stops when the client cancels.
#ifndef TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_
#define TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_

#include <cstddef>
#include <vector>

#include "absl/status/statusor.h"
#include "core/store/store.h"
#include "server/rpc/stored_stream.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class GetFramesReactor final
    : public StoredStreamReactor<v1::Frame, store::FrameRecord> {
 public:
  // Resolves the request and starts writing; `store` is not owned and must
  // outlive the call. Ends INVALID_ARGUMENT for a bad range, NOT_FOUND for
  // an unknown sequence, OUT_OF_RANGE for an index that is not stored.
  // Deletes itself when done.
  GetFramesReactor(store::Store* store, grpc::CallbackServerContext* context,
                   const v1::GetFramesRequest& request);

 private:
  // The records the request selects, in index order.
  absl::StatusOr<std::vector<store::FrameRecord>> Resolve(
      const v1::GetFramesRequest& request);
  absl::Status Fill(const store::FrameRecord& record, size_t position,
                    size_t total, v1::Frame* out) override;

  store::Store* const store_;
  const bool metadata_only_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_GET_FRAMES_REACTOR_H_
