// File: server/ops/call_limit.h
//
// CallLimit caps how many calls of one kind run at once. Every SelectFrames
// and Propagate call computes descriptors or ViT features over whole
// sequences on a worker thread of its own, and every SegmentLive stream
// keeps a worker thread and its reference set for as long as the robot
// drives; without a cap a burst of clients starts as many threads as it
// likes, and each slows down every other. A call beyond the cap is refused
// at once with RESOURCE_EXHAUSTED rather than queued: nothing is held for
// it, and the client knows to retry later (docs/api.md "Limits").
//
// Thread-safe.
#ifndef TRANSEG_SERVER_OPS_CALL_LIMIT_H_
#define TRANSEG_SERVER_OPS_CALL_LIMIT_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace transeg::server {

class CallLimit {
 public:
  // `calls` names what is counted in the refusal ("batch calls
  // (SelectFrames, Propagate)"), `option` the setting that changes the cap
  // ("--max_batch_calls"). `limit` <= 0: no cap.
  CallLimit(std::string calls, std::string option, int limit);
  CallLimit(const CallLimit&) = delete;
  CallLimit& operator=(const CallLimit&) = delete;

  // One place held by a running call; given back by Reset or when
  // destroyed. An empty (default-constructed, moved-from or reset) Slot
  // holds none. The CallLimit must outlive its Slots. Not thread-safe: one
  // thread at a time uses a Slot.
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept;
    Slot& operator=(Slot&& other) noexcept;
    ~Slot();

    // Gives the place back now. A call does so when its work is over,
    // before it finishes, so that a client that has seen the end of one
    // call can start the next at once.
    void Reset();

   private:
    friend class CallLimit;
    explicit Slot(CallLimit* limit) : limit_(limit) {}
    CallLimit* limit_ = nullptr;
  };

  // A place, or RESOURCE_EXHAUSTED naming the calls, the cap and the option
  // when `limit` calls already hold one.
  absl::StatusOr<Slot> Acquire();

  // Places held now.
  int in_use() const;

 private:
  void Release();

  const std::string calls_;
  const std::string option_;
  const int limit_;
  mutable absl::Mutex mu_;
  int in_use_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_OPS_CALL_LIMIT_H_
