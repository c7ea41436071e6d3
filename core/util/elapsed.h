// File: core/util/elapsed.h
//
// Wall time measured on the monotonic clock, in seconds, as the progress
// lines, the metrics and the reports print it.
#ifndef TRANSEG_CORE_UTIL_ELAPSED_H_
#define TRANSEG_CORE_UTIL_ELAPSED_H_

#include <chrono>

namespace transeg {

// Seconds from `start` (std::chrono::steady_clock) to now.
inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
      .count();
}

}  // namespace transeg

#endif  // TRANSEG_CORE_UTIL_ELAPSED_H_
