#include "server/rpc/labelling_service.h"

#include <set>

#include "core/util/status_macros.h"
#include "proto/grpc_status.h"
#include "server/rpc/get_frames_reactor.h"
#include "server/rpc/job_stream_reactor.h"
#include "server/rpc/proto_convert.h"
#include "server/rpc/refused_call.h"
#include "server/rpc/selection_job.h"
#include "server/rpc/submit_masks_reactor.h"
#include "server/rpc/upload_sequence_reactor.h"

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

grpc::ServerWriteReactor<v1::Pick>* LabellingService::SelectFrames(
    grpc::CallbackServerContext* /*context*/,
    const v1::SelectRequest* request) {
  absl::StatusOr<CallLimit::Slot> slot = batch_calls_->Acquire();
  if (!slot.ok()) {
    return new RefusedCall<grpc::ServerWriteReactor<v1::Pick>>(slot.status());
  }
  // Picks are built once the previous one is written (a queue of one): with
  // include_images a frame's bytes are read just before its write.
  const bool images = request->include_images();
  store::Store* store = store_;
  return new JobStreamReactor<v1::SelectRequest, v1::Pick>(
      *std::move(slot), jobs_, kSelectJobKind, *request,
      [images, store](v1::Pick& pick) -> absl::Status {
        if (!images) return absl::OkStatus();
        absl::StatusOr<std::string> bytes =
            store->ReadFrame(pick.sequence_id(), pick.index());
        if (!bytes.ok()) return bytes.status();
        pick.mutable_frame()->set_image(*std::move(bytes));
        return absl::OkStatus();
      },
      {.capacity = 1});
}

grpc::ServerUnaryReactor* LabellingService::GetAnnotationStatus(
    grpc::CallbackServerContext* context,
    const v1::AnnotationStatusRequest* request,
    v1::AnnotationStatus* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(
      ToGrpcStatus(AnnotationStatusOf(request->sequence_id(), response)));
  return reactor;
}

absl::Status LabellingService::AnnotationStatusOf(
    const std::string& sequence_id, v1::AnnotationStatus* out) const {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<store::PickRecord> picks,
                           store_->ListPicks(sequence_id));
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<store::MaskRecord> masks,
      store_->ListMasks(sequence_id, store::MaskKind::kAnnotation));
  std::set<int64_t> picked, annotated;
  for (const store::PickRecord& p : picks) picked.insert(p.index);
  for (const store::MaskRecord& m : masks) annotated.insert(m.index);
  out->set_sequence_id(sequence_id);
  for (int64_t i : picked) {
    out->add_picked(i);
    if (annotated.count(i) == 0) out->add_pending(i);
  }
  for (int64_t i : annotated) out->add_annotated(i);
  return absl::OkStatus();
}

}  // namespace transeg::server
