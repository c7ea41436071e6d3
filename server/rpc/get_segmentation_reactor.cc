// File: server/rpc/get_segmentation_reactor.cc
#include "server/rpc/get_segmentation_reactor.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::server {

GetSegmentationReactor::GetSegmentationReactor(
    const store::Store* store, grpc::CallbackServerContext* context,
    const v1::GetSegmentationRequest& request)
    : StoredStreamReactor(context), store_(store) {
  Start(Resolve(request));
}

absl::StatusOr<std::vector<store::MaskRecord>> GetSegmentationReactor::Resolve(
    const v1::GetSegmentationRequest& request) {
  TRANSEG_ASSIGN_OR_RETURN(const store::SequenceInfo info,
                           store_->GetSequence(request.sequence_id()));
  width_ = info.width;
  height_ = info.height;
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<store::MaskRecord> records,
      store_->ListMasks(request.sequence_id(), store::MaskKind::kPrediction));
  if (records.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", request.sequence_id(),
                     " has no stored segmentation: run Propagate first"));
  }
  return records;
}

absl::Status GetSegmentationReactor::Fill(const store::MaskRecord& record,
                                          size_t position, size_t total,
                                          v1::FrameSegmentation* out) {
  TRANSEG_ASSIGN_OR_RETURN(std::string png,
                           store_->ReadMask(record.sequence_id, record.index,
                                            store::MaskKind::kPrediction));
  out->set_sequence_id(record.sequence_id);
  out->set_index(record.index);
  v1::LabelMap* labels = out->mutable_labels();
  labels->set_width(width_);
  labels->set_height(height_);
  labels->set_png(std::move(png));
  out->set_confidence(record.confidence);
  out->set_frames_done(static_cast<int64_t>(position + 1));
  out->set_frames_total(static_cast<int64_t>(total));
  out->set_model(record.author);
  out->set_ontology(record.ontology);
  return absl::OkStatus();
}

}  // namespace transeg::server
