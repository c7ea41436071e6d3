// File: core/selection/frame_indices.h
//
// The check every list of frame indices of one sequence gets (keyframes,
// fixed keyframes): in range, no repeats.
#ifndef TRANSEG_CORE_SELECTION_FRAME_INDICES_H_
#define TRANSEG_CORE_SELECTION_FRAME_INDICES_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace transeg::selection {

// Sorts `frames` ascending; OK when each is a distinct frame of a sequence
// of `num_frames`. Errors: INVALID_ARGUMENT "<what> <k> is outside
// 0..<num_frames - 1>" or "<what> <k> is given twice" for the first
// offending frame in sorted order (`frames` is left sorted).
absl::Status SortDistinctFrames(std::vector<int>& frames, int num_frames,
                                absl::string_view what);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_FRAME_INDICES_H_
