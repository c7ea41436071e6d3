#include "server/labelling_service.h"

#include "server/get_frames_reactor.h"
#include "server/grpc_status.h"
#include "server/proto_convert.h"
#include "server/submit_masks_reactor.h"
#include "server/upload_sequence_reactor.h"

namespace transeg::server {

grpc::ServerReadReactor<v1::Frame>* LabellingService::UploadSequence(
    grpc::CallbackServerContext* /*context*/, v1::UploadSummary* summary) {
  return new UploadSequenceReactor(store_, metrics_, summary);
}

grpc::ServerReadReactor<v1::Mask>* LabellingService::SubmitMasks(
    grpc::CallbackServerContext* /*context*/, v1::MaskReceipt* receipt) {
  return new SubmitMasksReactor(store_, metrics_, receipt);
}

grpc::ServerUnaryReactor* LabellingService::ListSequences(
    grpc::CallbackServerContext* context,
    const v1::ListSequencesRequest* /*request*/,
    v1::ListSequencesResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::StatusOr<std::vector<store::SequenceInfo>> sequences =
      store_->ListSequences();
  if (sequences.ok()) {
    for (const store::SequenceInfo& info : *sequences)
      ToProto(info, response->add_sequences());
  }
  reactor->Finish(ToGrpcStatus(sequences.status()));
  return reactor;
}

grpc::ServerUnaryReactor* LabellingService::GetSequence(
    grpc::CallbackServerContext* context, const v1::GetSequenceRequest* request,
    v1::SequenceInfo* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::StatusOr<store::SequenceInfo> info =
      store_->GetSequence(request->sequence_id());
  if (info.ok()) ToProto(*info, response);
  reactor->Finish(ToGrpcStatus(info.status()));
  return reactor;
}

grpc::ServerWriteReactor<v1::Frame>* LabellingService::GetFrames(
    grpc::CallbackServerContext* context, const v1::GetFramesRequest* request) {
  return new GetFramesReactor(store_, context, *request);
}

}  // namespace transeg::server
