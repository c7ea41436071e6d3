// File: server/rpc/segment_live_reactor.h
//
// The reactor of one SegmentLive call: a robot streams frames and receives
// their label maps in the same order, propagated (core/propagation,
// LabelPropagator in live mode) from a stored reference set, the annotation
// masks of a stored sequence and their frames.
//
// Threads. gRPC callbacks only move messages and flags; a worker thread per
// call loads the reference set and segments the frames in arrival order, so
// no callback thread ever runs features or propagation. The write side, the
// worker and the call's end are server/rpc/worker_stream.h's; this class
// owns the read side.
//
// Back-pressure. At most SegmentLiveOptions::queue_frames frames of the call
// are held between reading and the end of their segmentation: a read is
// started only while fewer are held, so when the worker falls behind the
// reactor stops reading, gRPC stops granting HTTP/2 flow-control window and
// the robot's writes block. Results wait for one StartWrite at a time; when
// queue_frames results are waiting besides the one being written (a slow
// reader), the worker takes no new frame, which in turn stops the reads. No
// frame is dropped and the memory of a call is bounded whatever the two
// sides' speeds.
//
// Protocol (docs/api.md "SegmentLive"):
//   - The first message names the reference sequence and the model (empty:
//     "builtin"); later messages may leave them empty, or repeat them.
//   - Every frame of a call carries the first frame's sequence_id; indices
//     are >= 0 and strictly increasing (gaps allowed: a robot may skip
//     frames); every frame has the size of the reference sequence's frames.
//   - The client's half-close finishes the queued frames, then the call
//     ends OK. The first bad message ends the call with its status after the
//     results of the frames before it have been sent.
// Errors (each message names the live frame as "<sequence>/<index>"):
//   NOT_FOUND: unknown reference sequence or model;
//   FAILED_PRECONDITION: a reference sequence without annotation masks, or
//     whose masks hold no non-void class at the feature resolution, or mix
//     ontologies;
//   INVALID_ARGUMENT: no reference named in the first message, a different
//     reference or model later, a frame missing or of another sequence, an
//     index not above the previous one (or negative), an undecodable image,
//     a size other than the reference's;
//   CANCELLED: the client cancelled or went away;
//   those of the store (DATA_LOSS, INTERNAL) while loading the reference.
#ifndef TRANSEG_SERVER_RPC_SEGMENT_LIVE_REACTOR_H_
#define TRANSEG_SERVER_RPC_SEGMENT_LIVE_REACTOR_H_

#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "core/io/image.h"
#include "core/propagation/propagation_kernel.h"
#include "core/store/store.h"
#include "server/models/model_catalog.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/worker_stream.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

struct SegmentLiveOptions {
  // Frames of one call read but not yet segmented, at most; also the number
  // of results waiting to be sent at most. The back-pressure bound (>= 1).
  int queue_frames = 4;
  // Short side S of the DAVIS resize for features (as Propagate's default).
  int short_side = 480;
  // Pixels a live frame may declare, at most (ServerOptions).
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
  // DINO's propagation parameters (design.md §1.3 defaults) and threads.
  propagation::PropagationOptions propagation;
};

class SegmentLiveReactor final
    : public WorkerStreamReactor<
          grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>> {
 public:
  // Starts the worker and the first read. Deletes itself once the call is
  // done and the worker has returned, giving `slot` back when the work is
  // over. `store`, `models` and `metrics` are not owned and must outlive
  // the call (the server waits for its calls).
  // A stream follows the catalog: when its model's active version changes
  // mid-stream, the reference set is re-read with the new version and the
  // replies from then on name it (the propagation context restarts from
  // the references).
  SegmentLiveReactor(CallLimit::Slot slot, const store::Store* store,
                     const ModelCatalog* models, ServerMetrics* metrics,
                     const SegmentLiveOptions& options);

  void OnReadDone(bool ok) override;

 private:
  // Deleted by OnDone only (Session is complete in the .cc).
  ~SegmentLiveReactor() override;

  // The reference set, the propagator and the stream's fixed fields.
  struct Session;
  // A frame read and not yet taken by the worker.
  struct Received {
    v1::LiveFrame message;
    std::chrono::steady_clock::time_point read_at;
  };

  // The worker's body: SegmentFrames, then the end of the reads.
  absl::Status Produce() override;
  // Segments frames until the input ends, the call breaks or a frame fails.
  absl::Status SegmentFrames();
  // Stops the reads and drops the frames read and not segmented; returns
  // once no StartRead is being started (none may follow Finish).
  void EndReads();
  // Wakes the worker's wait for frames and stops the reads.
  void OnCancelled() override;
  // Resolves the model and loads the reference set named by the first
  // message into session_.
  absl::Status OpenSession(const v1::LiveFrame& first);
  // Reopens the session when the catalog now serves another version of
  // the session's model.
  absl::Status FollowModelSwap(const v1::LiveFrame& message);
  // Checks a later message against the fields the first one fixed.
  absl::Status CheckFixedFields(const v1::LiveFrame& message) const;
  // The label map of one frame; opens the session with the first one.
  absl::StatusOr<v1::FrameSegmentation> Segment(const v1::LiveFrame& message);
  // Whether a read may start now (and marks it claimed: the caller must
  // then call StartClaimedRead, after releasing mu_).
  bool ClaimReadLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // StartRead for a claimed read, then clears read_starting_.
  void StartClaimedRead();

  const store::Store* const store_;
  const ModelCatalog* const models_;
  ServerMetrics* const metrics_;
  const SegmentLiveOptions options_;
  // Touched by the worker only.
  std::unique_ptr<Session> session_;
  int64_t frames_done_ = 0;

  absl::Mutex mu_;
  std::deque<Received> received_ ABSL_GUARDED_BY(mu_);
  // Frames read and not yet segmented: received_ plus the worker's frame.
  int held_ ABSL_GUARDED_BY(mu_) = 0;
  bool read_in_flight_ ABSL_GUARDED_BY(mu_) = false;
  // The client half-closed (or the call broke): no more reads.
  bool reads_over_ ABSL_GUARDED_BY(mu_) = false;
  // Cancelled, or a write failed: stop as soon as possible.
  bool broken_ ABSL_GUARDED_BY(mu_) = false;
  // A read was claimed and its StartRead has not returned yet: the end
  // waits for it (no StartRead may follow Finish).
  bool read_starting_ ABSL_GUARDED_BY(mu_) = false;
  // The worker is ending the call: no read starts, frames read are dropped.
  bool ending_ ABSL_GUARDED_BY(mu_) = false;
  // The read buffer, used by one read at a time.
  v1::LiveFrame incoming_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SEGMENT_LIVE_REACTOR_H_
