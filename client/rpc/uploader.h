// File: client/rpc/uploader.h
//
// Resumable upload of a FrameSource into one sequence: asks the server which
// indices it already stores (with their SHA-256) and streams only the
// others, one frame per message. A re-run after an interruption (or of a
// finished upload) sends only what is missing, or nothing. A local frame
// whose index is stored with other bytes stops the upload (ALREADY_EXISTS)
// before anything else is sent.
#ifndef TRANSEG_CLIENT_RPC_UPLOADER_H_
#define TRANSEG_CLIENT_RPC_UPLOADER_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "client/rpc/client.h"
#include "client/io/frame_source.h"

namespace transeg::client {

struct UploadOptions {
  // Target sequence name (see Frame.sequence_id for the rules).
  std::string sequence_id;
  // Optional camera and robot identities stored with every frame.
  std::string camera_id;
  std::string robot_id;
  // Optional camera intrinsics, in pixels of the frames, sent with every
  // frame. When the sequence is stored without them (or with others), one
  // stored frame is sent again as well so that the server sets them (or
  // refuses the difference) even when no frame is new.
  std::optional<v1::CameraIntrinsics> intrinsics;
  // Draw a progress bar on stderr.
  bool show_progress = true;
};

struct UploadReport {
  // Frames the source produced.
  int64_t frames_in_source = 0;
  // Frames skipped because the server already stored their index.
  int64_t frames_skipped = 0;
  // Frames sent in this run, and their encoded bytes.
  int64_t frames_sent = 0;
  int64_t bytes_sent = 0;
  // Of the frames sent, those the server newly stored.
  int64_t frames_stored = 0;
  // The sequence after the upload.
  v1::SequenceInfo sequence;
};

// Errors: the source's read errors, or the server's status for the first
// rejected frame (frames sent before it stay stored; a re-run resumes), e.g.
// INVALID_ARGUMENT for intrinsics that differ from the sequence's.
absl::StatusOr<UploadReport> UploadFrames(Client& client, FrameSource& source,
                                          const UploadOptions& options);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_RPC_UPLOADER_H_
