// File: server/rpc/get_segmentation_reactor.cc
#include "server/rpc/get_segmentation_reactor.h"

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "proto/grpc_status.h"

namespace transeg::server {

GetSegmentationReactor::GetSegmentationReactor(
    const store::Store* store, grpc::CallbackServerContext* context,
    const v1::GetSegmentationRequest& request)
    : store_(store), context_(context) {
  const absl::Status resolved = Resolve(request);
  if (!resolved.ok()) {
    Finish(ToGrpcStatus(resolved));
    return;
  }
  WriteNext();
}

absl::Status GetSegmentationReactor::Resolve(
    const v1::GetSegmentationRequest& request) {
  TRANSEG_ASSIGN_OR_RETURN(const store::SequenceInfo info,
                           store_->GetSequence(request.sequence_id()));
  width_ = info.width;
  height_ = info.height;
  TRANSEG_ASSIGN_OR_RETURN(
      records_,
      store_->ListMasks(request.sequence_id(), store::MaskKind::kPrediction));
  if (records_.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", request.sequence_id(),
                     " has no stored segmentation: run Propagate first"));
  }
  return absl::OkStatus();
}

void GetSegmentationReactor::WriteNext() {
  if (context_->IsCancelled()) {
    Finish(grpc::Status::CANCELLED);
    return;
  }
  if (next_ == records_.size()) {
    Finish(grpc::Status::OK);
    return;
  }
  const store::MaskRecord& record = records_[next_++];
  absl::StatusOr<std::string> png = store_->ReadMask(
      record.sequence_id, record.index, store::MaskKind::kPrediction);
  if (!png.ok()) {
    Finish(ToGrpcStatus(png.status()));
    return;
  }
  message_.Clear();
  message_.set_sequence_id(record.sequence_id);
  message_.set_index(record.index);
  v1::LabelMap* labels = message_.mutable_labels();
  labels->set_width(width_);
  labels->set_height(height_);
  labels->set_png(*std::move(png));
  message_.set_confidence(record.confidence);
  message_.set_frames_done(static_cast<int64_t>(next_));
  message_.set_frames_total(static_cast<int64_t>(records_.size()));
  message_.set_model(record.author);
  message_.set_ontology(record.ontology);
  StartWrite(&message_);
}

void GetSegmentationReactor::OnWriteDone(bool ok) {
  if (!ok) {  // The client went away.
    Finish(grpc::Status::CANCELLED);
    return;
  }
  WriteNext();
}

}  // namespace transeg::server
