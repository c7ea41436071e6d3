#include "client/rpc/uploader.h"

#include <map>
#include <optional>

#include "absl/strings/str_cat.h"
#include "client/io/progress_bar.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

// Digests of the frames the server already stores, by index.
absl::StatusOr<std::map<int64_t, std::string>> StoredDigests(
    Client& client, const std::string& sequence_id) {
  std::map<int64_t, std::string> digests;
  v1::GetFramesRequest request;
  request.set_sequence_id(sequence_id);
  request.set_metadata_only(true);
  absl::Status status = client.GetFrames(request, [&](v1::Frame& frame) {
    digests[frame.index()] = frame.sha256();
    return true;
  });
  if (absl::IsNotFound(status)) return digests;  // a new sequence
  TRANSEG_RETURN_IF_ERROR(status);
  return digests;
}

// Whether the stored sequence lacks `intrinsics` (has none or others): then
// a frame must reach the server even if all are stored. False for a new
// sequence, whose first new frame sets them anyway.
absl::StatusOr<bool> LacksIntrinsics(Client& client,
                                     const std::string& sequence_id,
                                     const v1::CameraIntrinsics& intrinsics) {
  absl::StatusOr<v1::SequenceInfo> info = client.GetSequence(sequence_id);
  if (absl::IsNotFound(info.status())) return false;
  TRANSEG_RETURN_IF_ERROR(info.status());
  if (!info->has_intrinsics()) return true;
  const v1::CameraIntrinsics& k = info->intrinsics();
  return k.fx() != intrinsics.fx() || k.fy() != intrinsics.fy() ||
         k.cx() != intrinsics.cx() || k.cy() != intrinsics.cy();
}

}  // namespace

absl::StatusOr<UploadReport> UploadFrames(Client& client, FrameSource& source,
                                          const UploadOptions& options) {
  using DigestMap = std::map<int64_t, std::string>;
  TRANSEG_ASSIGN_OR_RETURN(const DigestMap stored,
                           StoredDigests(client, options.sequence_id));
  bool resend_one_stored = false;
  if (options.intrinsics) {
    TRANSEG_ASSIGN_OR_RETURN(
        resend_one_stored,
        LacksIntrinsics(client, options.sequence_id, *options.intrinsics));
  }

  UploadReport report;
  std::optional<ProgressBar> progress;
  if (options.show_progress) {
    progress.emplace(absl::StrCat("upload ", options.sequence_id),
                     source.size());
  }
  std::unique_ptr<Client::UploadStream> stream;  // opened only if needed
  // A source error ends the loop; the stream is still closed properly so
  // that what was sent is acknowledged, then the error is returned.
  absl::Status source_status;
  SourceFrame frame;
  v1::Frame message;
  while (true) {
    absl::StatusOr<bool> more = source.Next(&frame);
    if (!more.ok() || !*more) {
      source_status = more.status();
      break;
    }
    ++report.frames_in_source;
    absl::StatusOr<std::string> encoded = source.ReadEncoded();
    if (!encoded.ok()) {
      source_status = encoded.status();
      break;
    }
    if (auto it = stored.find(frame.index); it != stored.end()) {
      // Resume: skip what is stored, but never silently mix two different
      // recordings under one sequence name.
      if (it->second != Sha256Hex(*encoded)) {
        source_status = absl::AlreadyExistsError(
            absl::StrCat("frame ", options.sequence_id, "/", frame.index,
                         " is already stored with different bytes (is this "
                         "another recording?)"));
        break;
      }
      if (!resend_one_stored) {
        ++report.frames_skipped;
        if (progress) progress->Advance(1, 0);
        continue;
      }
      // The server answers "already present" and applies the intrinsics.
      resend_one_stored = false;
    }
    if (stream == nullptr) stream = client.StartUpload();
    message.set_sequence_id(options.sequence_id);
    message.set_index(frame.index);
    message.set_capture_time_ns(frame.capture_time_ns);
    message.set_camera_id(options.camera_id);
    message.set_robot_id(options.robot_id);
    if (options.intrinsics) *message.mutable_intrinsics() = *options.intrinsics;
    message.set_image(std::move(*encoded));
    const int64_t bytes = static_cast<int64_t>(message.image().size());
    if (!stream->Write(message)) break;  // Finish() below says why.
    ++report.frames_sent;
    report.bytes_sent += bytes;
    if (progress) progress->Advance(1, bytes);
  }
  if (progress) progress->Finish();
  if (stream != nullptr) {
    TRANSEG_ASSIGN_OR_RETURN(v1::UploadSummary summary, stream->Finish());
    report.frames_stored = summary.frames_stored();
  }
  TRANSEG_RETURN_IF_ERROR(source_status);
  if (report.frames_in_source > 0) {
    TRANSEG_ASSIGN_OR_RETURN(report.sequence,
                             client.GetSequence(options.sequence_id));
  }
  return report;
}

}  // namespace transeg::client
