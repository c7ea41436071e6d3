// File: core/selection/frame_indices.cc
#include "core/selection/frame_indices.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace transeg::selection {

absl::Status SortDistinctFrames(std::vector<int>& frames, int num_frames,
                                absl::string_view what) {
  std::sort(frames.begin(), frames.end());
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i] < 0 || frames[i] >= num_frames) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, " ", frames[i], " is outside 0..", num_frames - 1));
    }
    if (i > 0 && frames[i] == frames[i - 1]) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " ", frames[i], " is given twice"));
    }
  }
  return absl::OkStatus();
}

}  // namespace transeg::selection
