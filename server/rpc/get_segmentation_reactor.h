// File: server/rpc/get_segmentation_reactor.h
//
// The reactor of one GetSegmentation call: streams a sequence's stored
// predictions (the latest Propagate results) in index order, reading each
// mask's bytes only when the previous write is done (one mask in memory at a
// time, flow-controlled by the client; server/rpc/stored_stream.h). Stops
// when the client cancels.
#ifndef TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_
#define TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_

#include <cstddef>
#include <vector>

#include "absl/status/statusor.h"
#include "core/store/store.h"
#include "server/rpc/stored_stream.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class GetSegmentationReactor final
    : public StoredStreamReactor<v1::FrameSegmentation, store::MaskRecord> {
 public:
  // Lists the predictions and starts writing; `store` is not owned and
  // must outlive the call. Ends NOT_FOUND for an unknown sequence,
  // FAILED_PRECONDITION when it has no predictions. Deletes itself when
  // done.
  GetSegmentationReactor(const store::Store* store,
                         grpc::CallbackServerContext* context,
                         const v1::GetSegmentationRequest& request);

 private:
  // The predictions, in index order; sets the frame size.
  absl::StatusOr<std::vector<store::MaskRecord>> Resolve(
      const v1::GetSegmentationRequest& request);
  absl::Status Fill(const store::MaskRecord& record, size_t position,
                    size_t total, v1::FrameSegmentation* out) override;

  const store::Store* const store_;
  // The frame size (every mask has it).
  int width_ = 0;
  int height_ = 0;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_
