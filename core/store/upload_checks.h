// File: core/store/upload_checks.h
//
// The rules of the Store contract (store.h) that do not depend on where the
// rows live, internal to core/store and shared by every back end (SQLite,
// PostgreSQL), so that a rule and its message exist once:
//   - the checks of an upload before any storage is touched (ids, index,
//     sizes, intrinsics, confidence, ontology) and the decoding that learns a
//     frame's format and size;
//   - what a PutFrame transaction must write, decided from what it read
//     (PlanFrameWrite): write-once per (sequence, index), the size rule and
//     the intrinsics rule;
//   - the messages of the errors that name a frame, a mask or a pick.
// A back end reads and writes its rows; it decides nothing these decide.
#ifndef TRANSEG_CORE_STORE_UPLOAD_CHECKS_H_
#define TRANSEG_CORE_STORE_UPLOAD_CHECKS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/store/store.h"

namespace transeg::store {

// --- Frames -----------------------------------------------------------------

// The checks of `frame` that need no stored data, in this order: sequence id
// (ValidateSequenceId), index >= 0, non-empty bytes, intrinsics
// (ValidateIntrinsics), size limit.
// Errors: INVALID_ARGUMENT, or RESOURCE_EXHAUSTED for more than
// `max_frame_bytes` bytes; each message names the frame "<sequence>/<index>".
absl::Status CheckFrameUpload(const FrameUpload& frame,
                              int64_t max_frame_bytes);

// Decodes `frame.encoded` (at most `max_frame_pixels` declared pixels) and
// returns its record as far as the bytes tell: sha256 = `digest`, format,
// width, height and size_bytes. The other fields are left at their defaults.
// Errors: INVALID_ARGUMENT naming the frame when the bytes are not a
// decodable JPEG or PNG (or declare too many pixels).
absl::StatusOr<FrameRecord> DescribeFrame(const FrameUpload& frame,
                                          const std::string& digest,
                                          int64_t max_frame_pixels);

// Write-once: OK when (sequence, index) is free (`stored_digest` empty) or
// holds `digest`; ALREADY_EXISTS naming the frame when it holds other bytes.
absl::Status CheckStoredDigest(const FrameUpload& frame,
                               const std::string& digest,
                               const std::string& stored_digest);

// What a store knows of a sequence when it admits a frame into it.
struct StoredSequence {
  int width = 0;
  int height = 0;
  std::optional<CameraIntrinsics> intrinsics;
};

// What a PutFrame transaction writes.
struct FrameWrite {
  // The index is free: insert the frame's row (the outcome is kStored).
  // False: the same bytes are stored (kAlreadyPresent).
  bool insert_frame = false;
  // The sequence has no intrinsics and the frame carries some: set them.
  bool set_intrinsics = false;
};

// Decides PutFrame's writes from what its transaction read: `stored_digest`
// at (sequence, index) ("" when free) and the sequence's row (std::nullopt
// when the sequence is new). Applies, in order, write-once
// (CheckStoredDigest), the size rule (a new frame must have the sequence's
// size) and the intrinsics rule (a frame's intrinsics must equal the
// sequence's when it has some).
// REQUIRES: record.sha256 is the digest of frame.encoded; record's width and
// height are set unless stored_digest == record.sha256.
// Errors: ALREADY_EXISTS, or INVALID_ARGUMENT for the size or intrinsics
// rule; each message names the frame (and the sequence's size or intrinsics).
absl::StatusOr<FrameWrite> PlanFrameWrite(
    const FrameUpload& frame, const FrameRecord& record,
    const std::string& stored_digest,
    const std::optional<StoredSequence>& sequence);

// NOT_FOUND "sequence '<id>' does not exist".
absl::Status SequenceNotFoundError(absl::string_view id);

// NOT_FOUND "frame <sequence>/<index> is not stored" (ReadFrame).
absl::Status FrameNotStoredError(const std::string& id, int64_t index);

// --- Masks ------------------------------------------------------------------

// The checks of `mask` that need no stored data, in this order: non-empty
// PNG, non-empty ontology, confidence in [0, 1], size limit.
// Errors: INVALID_ARGUMENT, or RESOURCE_EXHAUSTED for more than
// `max_bytes` bytes; each message names the frame.
absl::Status CheckMaskUpload(const MaskUpload& mask, int64_t max_bytes);

// Decodes `mask.png` and checks that it is `width` x `height`, the size of
// its frame.
// Errors: INVALID_ARGUMENT naming the frame (undecodable, other size).
absl::Status CheckMaskImage(const MaskUpload& mask, int width, int height);

// A Status of `code` whose message is "mask of frame <sequence>/<index>:
// <why>", the form of every PutMask error.
absl::Status MaskError(absl::StatusCode code, const MaskUpload& mask,
                       absl::string_view why);

// True when `stored` already holds exactly what `mask` would store (its
// bytes by `digest`, ontology, author and confidence): PutMask is then
// kUnchanged.
bool SameMask(const MaskRecord& stored, const MaskUpload& mask,
              const std::string& digest);

// NOT_FOUND "frame <sequence>/<index> has no <kind>" (ReadMask).
absl::Status MaskNotStoredError(const std::string& id, int64_t index,
                                MaskKind kind);

// --- Picks ------------------------------------------------------------------

// INVALID_ARGUMENT when `round` is negative.
absl::Status CheckPicksRound(int round);

// INVALID_ARGUMENT naming the pick when its round is not `round` or its
// sequence is not among `sequences`.
absl::Status CheckPickInRound(const PickRecord& pick, int round,
                              const std::vector<std::string>& sequences);

// OUT_OF_RANGE "pick of frame <sequence>/<index>: the frame is not stored".
absl::Status PickFrameNotStoredError(const PickRecord& pick);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_UPLOAD_CHECKS_H_
