// File: server/rpc/get_segmentation_reactor.h
//
// The reactor of one GetSegmentation call: streams a sequence's stored
// predictions (the latest Propagate results) in index order, reading each
// mask's bytes only when the previous write is done (one mask in memory at a
// time, flow-controlled by the client). Stops when the client cancels.
#ifndef TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_
#define TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_

#include <vector>

#include "core/store/store.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class GetSegmentationReactor final
    : public grpc::ServerWriteReactor<v1::FrameSegmentation> {
 public:
  // Lists the predictions and starts writing; `store` is not owned and
  // must outlive the call. Ends NOT_FOUND for an unknown sequence,
  // FAILED_PRECONDITION when it has no predictions. Deletes itself when
  // done.
  GetSegmentationReactor(const store::Store* store,
                         grpc::CallbackServerContext* context,
                         const v1::GetSegmentationRequest& request);

  void OnWriteDone(bool ok) override;
  void OnDone() override { delete this; }

 private:
  absl::Status Resolve(const v1::GetSegmentationRequest& request);
  // Writes records_[next_] or finishes the call.
  void WriteNext();

  const store::Store* const store_;
  grpc::CallbackServerContext* const context_;
  // The frame size (every mask has it).
  int width_ = 0;
  int height_ = 0;
  std::vector<store::MaskRecord> records_;
  size_t next_ = 0;
  v1::FrameSegmentation message_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_GET_SEGMENTATION_REACTOR_H_
