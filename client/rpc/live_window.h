// LiveWindow bounds the frames a live robot has in flight on one SegmentLive
// stream: sent, result not yet read. The server's bounded queue alone does
// not bound a robot's latency, because frames also wait in the HTTP/2
// transport's buffers (docs/benchmarks.md "Load": up to 28 frames per stream
// with 16 robots, latency p50 6.3 s). Holding at most `max_in_flight` frames
// on the client bounds the latency near max_in_flight x the server's time per
// frame, whatever the transport buffers.
//
// A real-time source (a camera, or frames paced like one) cannot wait for a
// place: its frame that finds the window full is dropped, so the robot always
// sends its newest frame. A recorded source waits instead and loses nothing.
//
// Results of a SegmentLive stream come back in the order the frames were sent
// (proto/transeg/v1/segmentation.proto), so the window is a FIFO and each
// result must be for its oldest frame.
//
// Thread-safe: one thread sends (Admit), another reads (Complete, Close).
#ifndef TRANSEG_CLIENT_RPC_LIVE_WINDOW_H_
#define TRANSEG_CLIENT_RPC_LIVE_WINDOW_H_

#include <chrono>
#include <cstdint>
#include <deque>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace transeg::client {

class LiveWindow {
 public:
  struct Options {
    // Most frames in flight at once; 0: no bound (every frame is admitted).
    int max_in_flight = 2;
    // When the window is full: true drops the frame (real-time sources);
    // false blocks Admit until a result frees a place (recorded sources).
    bool drop_when_full = false;
  };

  explicit LiveWindow(const Options& options);

  enum class Admission {
    kSend,     // The frame is in flight from now on: send it.
    kDropped,  // The window was full and drop_when_full is set: skip it.
    kClosed,   // Close() was called: the stream is over, send nothing more.
  };
  // Asks a place for frame `index` (indices increase). Blocks while the
  // window is full unless drop_when_full is set.
  Admission Admit(int64_t index);

  // The result of frame `index` has been read: frees its place and returns
  // how long it was in flight, in seconds. FAILED_PRECONDITION when `index`
  // is not the oldest frame in flight (a result out of order, twice, or for
  // a frame never admitted); the window is unchanged then.
  absl::StatusOr<double> Complete(int64_t index);

  // The stream has ended: a blocked Admit returns false, as do later ones.
  void Close();

  int64_t admitted() const;
  int64_t dropped() const;
  // The most frames that were in flight at once.
  int64_t max_in_flight_seen() const;

 private:
  using Clock = std::chrono::steady_clock;
  struct InFlight {
    int64_t index = 0;
    Clock::time_point admitted_at;
  };
  bool HasRoom() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool ClosedOrHasRoom() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Options options_;
  mutable absl::Mutex mu_;
  std::deque<InFlight> in_flight_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  int64_t admitted_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t dropped_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t max_in_flight_seen_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_RPC_LIVE_WINDOW_H_
