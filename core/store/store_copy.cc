#include "core/store/store_copy.h"

#include <limits>
#include <map>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// `status` with the sequence it happened on in front of its message.
absl::Status InSequence(const std::string& id, const absl::Status& status) {
  return absl::Status(status.code(), absl::StrCat("copying sequence '", id,
                                                  "': ", status.message()));
}

absl::Status CopyFrames(const Store& from, Store& to, const SequenceInfo& info,
                        StoreCopyCounts& counts) {
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<FrameRecord> frames,
      from.ListFrames(info.id, 0, std::numeric_limits<int64_t>::max()));
  for (const FrameRecord& record : frames) {
    TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                             from.ReadFrame(info.id, record.index));
    FrameUpload upload;
    upload.sequence_id = info.id;
    upload.index = record.index;
    upload.capture_time_ns = record.capture_time_ns;
    upload.camera_id = record.camera_id;
    upload.robot_id = record.robot_id;
    upload.intrinsics = info.intrinsics;
    const int64_t size = static_cast<int64_t>(bytes.size());
    upload.encoded = std::move(bytes);
    TRANSEG_ASSIGN_OR_RETURN(const PutOutcome outcome, to.PutFrame(upload));
    if (outcome == PutOutcome::kStored) {
      ++counts.frames_copied;
      counts.bytes_copied += size;
    } else {
      ++counts.frames_skipped;
    }
  }
  return absl::OkStatus();
}

absl::Status CopyMasks(const Store& from, Store& to, const std::string& id,
                       StoreCopyCounts& counts) {
  for (MaskKind kind :
       {MaskKind::kAnnotation, MaskKind::kGroundTruth, MaskKind::kPrediction}) {
    TRANSEG_ASSIGN_OR_RETURN(std::vector<MaskRecord> masks,
                             from.ListMasks(id, kind));
    for (const MaskRecord& record : masks) {
      MaskUpload upload;
      upload.sequence_id = id;
      upload.index = record.index;
      upload.kind = kind;
      TRANSEG_ASSIGN_OR_RETURN(upload.png,
                               from.ReadMask(id, record.index, kind));
      upload.ontology = record.ontology;
      upload.author = record.author;
      upload.confidence = record.confidence;
      const int64_t size = static_cast<int64_t>(upload.png.size());
      TRANSEG_ASSIGN_OR_RETURN(const MaskOutcome outcome, to.PutMask(upload));
      if (outcome == MaskOutcome::kUnchanged) {
        ++counts.masks_skipped;
      } else {
        ++counts.masks_copied;
        counts.bytes_copied += size;
      }
    }
  }
  return absl::OkStatus();
}

absl::Status CopyPicks(const Store& from, Store& to, const std::string& id,
                       StoreCopyCounts& counts) {
  TRANSEG_ASSIGN_OR_RETURN(std::vector<PickRecord> picks, from.ListPicks(id));
  std::map<int, std::vector<PickRecord>> rounds;
  for (PickRecord& pick : picks) rounds[pick.round].push_back(std::move(pick));
  for (const auto& [round, round_picks] : rounds) {
    TRANSEG_RETURN_IF_ERROR(to.PutPicks(round, {id}, round_picks));
    counts.picks += static_cast<int64_t>(round_picks.size());
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<StoreCopyCounts> CopyStore(const Store& from, Store& to,
                                          const StoreCopyProgress& progress) {
  StoreCopyCounts counts;
  TRANSEG_ASSIGN_OR_RETURN(std::vector<SequenceInfo> sequences,
                           from.ListSequences());
  for (const SequenceInfo& info : sequences) {
    // Frames first: masks and picks need their frames in `to`.
    absl::Status status = CopyFrames(from, to, info, counts);
    if (status.ok()) status = CopyMasks(from, to, info.id, counts);
    if (status.ok()) status = CopyPicks(from, to, info.id, counts);
    if (!status.ok()) return InSequence(info.id, status);
    ++counts.sequences;
    if (progress) progress(info.id, counts);
  }
  return counts;
}

}  // namespace transeg::store
