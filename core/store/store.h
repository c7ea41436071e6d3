// File: core/store/store.h
//
// The Store holds uploaded frame sequences durably: metadata rows plus the
// encoded frame bytes. It is the only place the services keep state. The
// embedded default is the SQLite implementation (sqlite_store.h); replicas
// share a PostgreSQL one (postgres_store.h) over a BlobStore.
//
// Contract shared by every implementation (tests/core/store/
// store_conformance_test.cc checks it against each):
//   - PutFrame returns OK only after the frame's bytes and its row are
//     durable (survive a process crash or power loss), never before.
//   - (sequence, index) is write-once: the same bytes again are a no-op,
//     different bytes are ALREADY_EXISTS.
//   - All frames of a sequence have the size of its first stored frame.
//   - These hold for several Store instances on the same data at once
//     (replicas, processes), not only for the threads of one.
//   - Every method is thread-safe.
// Back ends reached over a network add, to every method's errors below,
// UNAVAILABLE (the service cannot be reached: retry later) and ABORTED (a
// write kept losing conflicts with other writers); postgres_store.h.
#ifndef TRANSEG_CORE_STORE_STORE_H_
#define TRANSEG_CORE_STORE_STORE_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace transeg::store {

// Pinhole intrinsics in pixels of the stored frame (x right, y down, origin
// at the top-left corner of the image). Valid: all finite, fx, fy > 0.
struct CameraIntrinsics {
  double fx = 0;
  double fy = 0;
  double cx = 0;
  double cy = 0;
  bool operator==(const CameraIntrinsics&) const = default;
};

// One frame as a client uploads it.
struct FrameUpload {
  // Sequence name: 1-128 characters of [A-Za-z0-9._-].
  std::string sequence_id;
  // Position of the frame in its sequence, >= 0. Need not be contiguous.
  int64_t index = -1;
  // Capture time in nanoseconds since the Unix epoch; 0 when unknown.
  int64_t capture_time_ns = 0;
  // Optional identity of the camera and the robot that recorded the frame.
  std::string camera_id;
  std::string robot_id;
  // The encoded image, JPEG or PNG, stored byte for byte as sent.
  std::string encoded;
  // Optional camera intrinsics. The first frame of a sequence that carries
  // them sets the sequence's; later frames must carry the same or none.
  std::optional<CameraIntrinsics> intrinsics;
};

// A stored frame's metadata.
struct FrameRecord {
  std::string sequence_id;
  int64_t index = 0;
  int64_t capture_time_ns = 0;
  std::string camera_id;
  std::string robot_id;
  // Lowercase hex SHA-256 of the encoded bytes (the blob's name).
  std::string sha256;
  // "jpeg" or "png".
  std::string format;
  // Decoded size in pixels.
  int width = 0;
  int height = 0;
  // Size of the encoded bytes.
  int64_t size_bytes = 0;
  // When the store made the frame durable, ns since the Unix epoch.
  int64_t stored_time_ns = 0;
};

// Half-open range of frame indices [begin, end).
struct IndexRange {
  int64_t begin = 0;
  int64_t end = 0;
  bool operator==(const IndexRange&) const = default;
};

struct SequenceInfo {
  std::string id;
  // Number of stored frames.
  int64_t frame_count = 0;
  // Frame size in pixels (that of every stored frame).
  int width = 0;
  int height = 0;
  // The stored indices as sorted, disjoint, non-adjacent ranges.
  std::vector<IndexRange> stored_ranges;
  // Sum of the encoded frame sizes.
  int64_t total_bytes = 0;
  // Time of the first and of the latest stored frame, ns since the epoch.
  int64_t created_time_ns = 0;
  int64_t updated_time_ns = 0;
  // Set by the first frame that carried intrinsics; absent when none did.
  std::optional<CameraIntrinsics> intrinsics;
};

// What a stored label map is. A frame holds at most one label map of each
// kind; sending one again replaces it (annotators correct masks that way, a
// new propagation run replaces the previous run's predictions).
enum class MaskKind {
  kAnnotation,   // Drawn by an annotator on a picked frame; the propagation
                 // context.
  kGroundTruth,  // Reference labels uploaded for scoring (CI); never used as
                 // propagation context.
  kPrediction,   // Written by a propagation run.
};

// "annotation", "ground_truth" or "prediction".
const char* MaskKindName(MaskKind kind);

// One label map for a stored frame.
struct MaskUpload {
  std::string sequence_id;
  int64_t index = -1;
  MaskKind kind = MaskKind::kAnnotation;
  // The label PNG (grey ids or palette indices), stored byte for byte. The
  // caller has checked its ids against `ontology`; the store checks that it
  // decodes to the frame's size.
  std::string png;
  // Name of the built-in ontology the ids refer to ("rellis", "davis", ...).
  std::string ontology;
  // Who made it, for audit: the annotator's name, or for predictions the
  // model that produced it.
  std::string author;
  // Predictions: mean per-pixel confidence in [0, 1]; 0 for other kinds.
  double confidence = 0;
};

struct MaskRecord {
  std::string sequence_id;
  int64_t index = 0;
  MaskKind kind = MaskKind::kAnnotation;
  // Lowercase hex SHA-256 of the PNG bytes.
  std::string sha256;
  std::string ontology;
  std::string author;
  double confidence = 0;
  int64_t size_bytes = 0;
  // When the store made this version durable, ns since the Unix epoch.
  int64_t stored_time_ns = 0;
};

enum class MaskOutcome {
  kStored,     // The frame had no mask of this kind; it has one now.
  kReplaced,   // The frame's previous mask of this kind was replaced.
  kUnchanged,  // The same bytes, ontology, author and confidence were
               // already stored.
};

// One frame chosen for annotation by a selection round.
struct PickRecord {
  std::string sequence_id;
  int64_t index = 0;
  // Selection round (0 = the first, diversity only; later rounds may use a
  // student's uncertainty).
  int round = 0;
  // Position in the round's pick order, 0-based, over all its sequences.
  int rank = 0;
  // The terms of eq. 3: min descriptor distance to the earlier picks, the
  // student's uncertainty, and score = diversity + lambda * uncertainty;
  // for "propagation" 0, 0 and the sequence's predicted propagation error.
  double diversity = 0;
  double uncertainty = 0;
  double score = 0;
  // "propagation", "diversity" or "diversity+uncertainty".
  std::string strategy;
  // The frames this pick is the keyframe for (propagation batch).
  IndexRange batch;
  int64_t stored_time_ns = 0;
};

enum class PutOutcome {
  kStored,          // The frame was new and is now durable.
  kAlreadyPresent,  // The same bytes were already stored: nothing changed.
};

class Store {
 public:
  virtual ~Store() = default;

  // Validates and durably stores one frame. A frame with intrinsics sets
  // the sequence's when it has none yet, also when the frame itself was
  // already stored (a re-sent frame is how intrinsics reach a sequence that
  // was uploaded without them).
  // Errors, each message naming the frame as "<sequence>/<index>":
  //   INVALID_ARGUMENT: bad sequence id, negative index, empty bytes, bytes
  //     that are not a decodable JPEG/PNG, a size that differs from the
  //     sequence's, invalid intrinsics (ValidateIntrinsics), or intrinsics
  //     that differ from the sequence's (the message gives both);
  //   RESOURCE_EXHAUSTED: the encoded frame exceeds the store's size limit,
  //     or the store's disk is full (the message names the data directory;
  //     nothing is then acknowledged and earlier frames stay intact);
  //   ALREADY_EXISTS: the index holds different bytes;
  //   INTERNAL: I/O or database failure (nothing is then acknowledged).
  virtual absl::StatusOr<PutOutcome> PutFrame(const FrameUpload& frame) = 0;

  // Errors: NOT_FOUND for an unknown sequence.
  virtual absl::StatusOr<SequenceInfo> GetSequence(
      const std::string& id) const = 0;

  // All sequences, ordered by id.
  virtual absl::StatusOr<std::vector<SequenceInfo>> ListSequences() const = 0;

  // Records of the stored frames with begin <= index < end, in index order.
  // Errors: NOT_FOUND for an unknown sequence.
  virtual absl::StatusOr<std::vector<FrameRecord>> ListFrames(
      const std::string& id, int64_t begin, int64_t end) const = 0;

  // The encoded bytes of one frame, verified against its digest.
  // Errors: NOT_FOUND (sequence or index), DATA_LOSS when the bytes on disk
  // no longer match the digest.
  virtual absl::StatusOr<std::string> ReadFrame(const std::string& id,
                                                int64_t index) const = 0;

  // Durably stores (or replaces) the mask of kind `mask.kind` of a stored
  // frame.
  // Errors, each message naming the frame as "<sequence>/<index>":
  //   NOT_FOUND: unknown sequence;
  //   OUT_OF_RANGE: the index holds no frame;
  //   INVALID_ARGUMENT: empty or undecodable PNG, a size that differs from
  //     the frame's, an empty ontology name, a confidence outside [0, 1];
  //   RESOURCE_EXHAUSTED: larger than the store's frame size limit, or the
  //     store's disk is full (as for PutFrame);
  //   INTERNAL: I/O or database failure (nothing is then acknowledged).
  virtual absl::StatusOr<MaskOutcome> PutMask(const MaskUpload& mask) = 0;

  // Records of the sequence's masks of `kind`, in index order.
  // Errors: NOT_FOUND for an unknown sequence.
  virtual absl::StatusOr<std::vector<MaskRecord>> ListMasks(
      const std::string& id, MaskKind kind) const = 0;

  // The PNG bytes of one frame's mask of `kind`, verified against its digest.
  // Errors: NOT_FOUND (sequence or mask), DATA_LOSS on corrupt bytes.
  virtual absl::StatusOr<std::string> ReadMask(const std::string& id,
                                               int64_t index,
                                               MaskKind kind) const = 0;

  // Durably records a selection round: for every sequence in `sequences`,
  // the round's earlier picks are replaced by those of `picks` that name it
  // (none: the round picked nothing there). One transaction: a reader sees
  // the old round or the new one, never a mix.
  // Errors: INVALID_ARGUMENT for a negative round or a pick whose round or
  // sequence is not among the arguments; NOT_FOUND for an unknown sequence;
  // OUT_OF_RANGE for a pick of a frame that is not stored (naming it);
  // RESOURCE_EXHAUSTED when the store's disk is full; INTERNAL on other I/O
  // failure.
  virtual absl::Status PutPicks(int round,
                                const std::vector<std::string>& sequences,
                                const std::vector<PickRecord>& picks) = 0;

  // The sequence's picks of every round, ordered by round then rank.
  // Errors: NOT_FOUND for an unknown sequence.
  virtual absl::StatusOr<std::vector<PickRecord>> ListPicks(
      const std::string& id) const = 0;
};

// Returns OK when `id` is a valid sequence id, INVALID_ARGUMENT saying why not.
absl::Status ValidateSequenceId(const std::string& id);

// The rule every name the store keeps follows (sequence ids, job ids): 1 to
// `max_length` characters of [A-Za-z0-9] and `punctuation`. Returns OK, or
// INVALID_ARGUMENT naming `what` ("sequence id") and what is wrong.
absl::Status ValidateName(absl::string_view what, const std::string& id,
                          size_t max_length, absl::string_view punctuation);

// Returns OK when all four values are finite and fx, fy > 0,
// INVALID_ARGUMENT saying which value is wrong otherwise.
absl::Status ValidateIntrinsics(const CameraIntrinsics& intrinsics);

// "<sequence>/<index>": how every message names a frame (docs/architecture.md
// "Errors").
std::string FrameName(const std::string& sequence, int64_t index);

// "fx=<fx> fy=<fy> cx=<cx> cy=<cy>", for messages.
std::string FormatIntrinsics(const CameraIntrinsics& intrinsics);

// Turns a sorted list of distinct indices into maximal ranges.
std::vector<IndexRange> IndicesToRanges(
    const std::vector<int64_t>& sorted_indices);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_STORE_H_
