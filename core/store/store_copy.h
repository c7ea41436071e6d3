// File: core/store/store_copy.h
//
// Copies everything one Store holds into another, through the Store
// interface only, so it moves an embedded SQLite store into PostgreSQL +
// a bucket (transeg-server --migrate-store FROM TO) and back, or between
// any two back ends.
#ifndef TRANSEG_CORE_STORE_STORE_COPY_H_
#define TRANSEG_CORE_STORE_STORE_COPY_H_

#include <cstdint>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "core/store/store.h"

namespace transeg::store {

struct StoreCopyCounts {
  int64_t sequences = 0;
  // Frames and masks written to the destination by this run; the ones it
  // held already (an earlier, interrupted run) are counted as skipped.
  int64_t frames_copied = 0;
  int64_t frames_skipped = 0;
  int64_t masks_copied = 0;
  int64_t masks_skipped = 0;
  int64_t picks = 0;
  int64_t bytes_copied = 0;
};

// Called after each sequence with the counts so far.
using StoreCopyProgress =
    std::function<void(const std::string& sequence, const StoreCopyCounts&)>;

// Copies every sequence of `from` into `to`: its frames with their capture
// time, camera, robot and intrinsics (byte for byte, same digests), its
// masks of every kind with ontology, author and confidence, and its picks
// of every round. The destination's stored_time_ns are its own.
// Idempotent and resumable: what `to` holds already is skipped (the Store's
// write-once rule makes a re-run a no-op), so an interrupted copy is
// finished by running it again. Picks replace the destination's picks of
// the same rounds.
// Errors: the first error of either store, naming the sequence (and frame)
// it happened on; ALREADY_EXISTS when `to` holds other bytes at a frame of
// `from` (two different stores): nothing is then overwritten.
absl::StatusOr<StoreCopyCounts> CopyStore(const Store& from, Store& to,
                                          const StoreCopyProgress& progress);

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_STORE_COPY_H_
