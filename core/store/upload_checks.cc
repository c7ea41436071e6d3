#include "core/store/upload_checks.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/io/image.h"

namespace transeg::store {

absl::Status CheckFrameUpload(const FrameUpload& frame,
                              int64_t max_frame_bytes) {
  const std::string name = FrameName(frame.sequence_id, frame.index);
  if (absl::Status s = ValidateSequenceId(frame.sequence_id); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", name, ": ", s.message()));
  }
  if (frame.index < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", name, ": index is negative"));
  }
  if (frame.encoded.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", name, ": image bytes are empty"));
  }
  if (frame.intrinsics) {
    if (absl::Status s = ValidateIntrinsics(*frame.intrinsics); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", name, ": ", s.message()));
    }
  }
  if (static_cast<int64_t>(frame.encoded.size()) > max_frame_bytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat("frame ", name, ": ", frame.encoded.size(),
                     " bytes exceed the limit of ", max_frame_bytes));
  }
  return absl::OkStatus();
}

absl::StatusOr<FrameRecord> DescribeFrame(const FrameUpload& frame,
                                          const std::string& digest,
                                          int64_t max_frame_pixels) {
  absl::StatusOr<cv::Mat> image =
      io::DecodeImage(frame.encoded, max_frame_pixels);
  if (!image.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", FrameName(frame.sequence_id, frame.index), ": ",
                     image.status().message()));
  }
  FrameRecord record;
  record.sha256 = digest;
  record.format = io::ImageFormatName(io::SniffImageFormat(frame.encoded));
  record.width = image->cols;
  record.height = image->rows;
  record.size_bytes = static_cast<int64_t>(frame.encoded.size());
  return record;
}

absl::Status CheckStoredDigest(const FrameUpload& frame,
                               const std::string& digest,
                               const std::string& stored_digest) {
  if (stored_digest.empty() || stored_digest == digest) {
    return absl::OkStatus();
  }
  return absl::AlreadyExistsError(
      absl::StrCat("frame ", FrameName(frame.sequence_id, frame.index),
                   " is already stored with different bytes"));
}

absl::StatusOr<FrameWrite> PlanFrameWrite(
    const FrameUpload& frame, const FrameRecord& record,
    const std::string& stored_digest,
    const std::optional<StoredSequence>& sequence) {
  const std::string name = FrameName(frame.sequence_id, frame.index);
  if (absl::Status s = CheckStoredDigest(frame, record.sha256, stored_digest);
      !s.ok()) {
    return s;
  }
  const bool already_present = stored_digest == record.sha256;
  if (!already_present && sequence &&
      (sequence->width != record.width || sequence->height != record.height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", name, " is ", record.width, "x", record.height,
                     " but sequence '", frame.sequence_id, "' holds ",
                     sequence->width, "x", sequence->height, " frames"));
  }
  // The first frame with intrinsics sets the sequence's; every later one
  // must agree exactly (the same calibration sent again), because one
  // sequence is one camera and a depth trainer reads one K per sequence.
  const std::optional<CameraIntrinsics> known =
      sequence ? sequence->intrinsics : std::nullopt;
  if (frame.intrinsics && known && *known != *frame.intrinsics) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame ", name, " has intrinsics ",
                     FormatIntrinsics(*frame.intrinsics), " but sequence '",
                     frame.sequence_id, "' has ", FormatIntrinsics(*known)));
  }
  FrameWrite write;
  write.insert_frame = !already_present;
  write.set_intrinsics = frame.intrinsics.has_value() && !known;
  return write;
}

absl::Status SequenceNotFoundError(absl::string_view id) {
  return absl::NotFoundError(
      absl::StrCat("sequence '", id, "' does not exist"));
}

absl::Status FrameNotStoredError(const std::string& id, int64_t index) {
  return absl::NotFoundError(
      absl::StrCat("frame ", FrameName(id, index), " is not stored"));
}

absl::Status MaskError(absl::StatusCode code, const MaskUpload& mask,
                       absl::string_view why) {
  return absl::Status(
      code, absl::StrCat("mask of frame ",
                         FrameName(mask.sequence_id, mask.index), ": ", why));
}

absl::Status CheckMaskUpload(const MaskUpload& mask, int64_t max_bytes) {
  constexpr absl::StatusCode kInvalid = absl::StatusCode::kInvalidArgument;
  if (mask.png.empty()) return MaskError(kInvalid, mask, "PNG bytes are empty");
  if (mask.ontology.empty()) {
    return MaskError(kInvalid, mask, "ontology is empty");
  }
  if (!(mask.confidence >= 0 && mask.confidence <= 1)) {
    return MaskError(
        kInvalid, mask,
        absl::StrCat("confidence ", mask.confidence, " is outside [0, 1]"));
  }
  if (static_cast<int64_t>(mask.png.size()) > max_bytes) {
    return MaskError(absl::StatusCode::kResourceExhausted, mask,
                     absl::StrCat(mask.png.size(),
                                  " bytes exceed the limit of ", max_bytes));
  }
  return absl::OkStatus();
}

absl::Status CheckMaskImage(const MaskUpload& mask, int width, int height) {
  constexpr absl::StatusCode kInvalid = absl::StatusCode::kInvalidArgument;
  absl::StatusOr<cv::Mat> image = io::DecodeImage(mask.png);
  if (!image.ok()) return MaskError(kInvalid, mask, image.status().message());
  if (image->cols != width || image->rows != height) {
    return MaskError(kInvalid, mask,
                     absl::StrCat("it is ", image->cols, "x", image->rows,
                                  " but the frame is ", width, "x", height));
  }
  return absl::OkStatus();
}

bool SameMask(const MaskRecord& stored, const MaskUpload& mask,
              const std::string& digest) {
  return stored.sha256 == digest && stored.ontology == mask.ontology &&
         stored.author == mask.author && stored.confidence == mask.confidence;
}

absl::Status MaskNotStoredError(const std::string& id, int64_t index,
                                MaskKind kind) {
  return absl::NotFoundError(absl::StrCat("frame ", FrameName(id, index),
                                          " has no ", MaskKindName(kind)));
}

absl::Status CheckPicksRound(int round) {
  if (round < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("selection round ", round, " is negative"));
  }
  return absl::OkStatus();
}

absl::Status CheckPickInRound(const PickRecord& pick, int round,
                              const std::vector<std::string>& sequences) {
  if (pick.round != round || std::find(sequences.begin(), sequences.end(),
                                       pick.sequence_id) == sequences.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("pick of frame ", FrameName(pick.sequence_id, pick.index),
                     " in round ", pick.round, " is not part of round ", round,
                     " over the given sequences"));
  }
  return absl::OkStatus();
}

absl::Status PickFrameNotStoredError(const PickRecord& pick) {
  return absl::OutOfRangeError(
      absl::StrCat("pick of frame ", FrameName(pick.sequence_id, pick.index),
                   ": the frame is not stored"));
}

}  // namespace transeg::store
