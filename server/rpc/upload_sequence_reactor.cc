#include "server/rpc/upload_sequence_reactor.h"

#include "absl/strings/str_cat.h"
#include "proto/grpc_status.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

UploadSequenceReactor::UploadSequenceReactor(store::Store* store,
                                             ServerMetrics* metrics,
                                             v1::UploadSummary* summary)
    : store_(store), metrics_(metrics), summary_(summary) {
  StartRead(&frame_);
}

void UploadSequenceReactor::OnReadDone(bool ok) {
  if (!ok) {  // The client closed its side (or the call broke): report.
    FinishWith(absl::OkStatus());
    return;
  }
  const int64_t bytes = static_cast<int64_t>(frame_.image().size());
  summary_->set_bytes_received(summary_->bytes_received() + bytes);
  store::FrameUpload upload = ToFrameUpload(&frame_);
  // PutFrame blocks until the frame is durable: only then is the next frame
  // read, and only then may the final summary count it.
  absl::StatusOr<store::PutOutcome> outcome = store_->PutFrame(upload);
  if (!outcome.ok()) {
    FinishWith(absl::Status(
        outcome.status().code(),
        absl::StrCat(outcome.status().message(), " (",
                     summary_->frames_stored(),
                     " frames stored earlier in this stream are kept)")));
    return;
  }
  touched_sequences_.insert(upload.sequence_id);
  if (*outcome == store::PutOutcome::kStored) {
    summary_->set_frames_stored(summary_->frames_stored() + 1);
    metrics_->AddIngestedFrame(bytes);
  } else {
    summary_->set_frames_already_present(summary_->frames_already_present() +
                                         1);
  }
  frame_.Clear();
  StartRead(&frame_);
}

void UploadSequenceReactor::FinishWith(absl::Status status) {
  if (status.ok()) {
    for (const std::string& id : touched_sequences_) {
      absl::StatusOr<store::SequenceInfo> info = store_->GetSequence(id);
      if (!info.ok()) {
        status = info.status();
        break;
      }
      ToProto(*info, summary_->add_sequences());
    }
  }
  Finish(ToGrpcStatus(status));
}

}  // namespace transeg::server
