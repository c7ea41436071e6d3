// File: server/rpc/upload_sequence_reactor.cc
#include "server/rpc/upload_sequence_reactor.h"

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

UploadSequenceReactor::UploadSequenceReactor(store::Store* store,
                                             ServerMetrics* metrics,
                                             v1::UploadSummary* summary)
    : store_(store), metrics_(metrics), summary_(summary) {
  StartReading();
}

absl::Status UploadSequenceReactor::Ingest(v1::Frame* frame) {
  const int64_t bytes = static_cast<int64_t>(frame->image().size());
  summary_->set_bytes_received(summary_->bytes_received() + bytes);
  store::FrameUpload upload = ToFrameUpload(frame);
  // PutFrame blocks until the frame is durable: only then is the next frame
  // read, and only then may the final summary count it.
  TRANSEG_ASSIGN_OR_RETURN(const store::PutOutcome outcome,
                           store_->PutFrame(upload));
  touched_sequences_.insert(upload.sequence_id);
  if (outcome == store::PutOutcome::kStored) {
    summary_->set_frames_stored(summary_->frames_stored() + 1);
    metrics_->AddIngestedFrame(bytes);
  } else {
    summary_->set_frames_already_present(summary_->frames_already_present() +
                                         1);
  }
  return absl::OkStatus();
}

std::string UploadSequenceReactor::Kept() const {
  return absl::StrCat(summary_->frames_stored(),
                      " frames stored earlier in this stream");
}

absl::Status UploadSequenceReactor::Summarize() {
  for (const std::string& id : touched_sequences_) {
    TRANSEG_ASSIGN_OR_RETURN(const store::SequenceInfo info,
                             store_->GetSequence(id));
    ToProto(info, summary_->add_sequences());
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
