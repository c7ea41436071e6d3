// File: client/io/progress_bar.h
//
// A one-line progress display on stderr: frames done / total, throughput in
// MB/s and the estimated time left. On a terminal it redraws in place (at
// most 10 times a second); otherwise it prints only the final line, so logs
// stay readable.
#ifndef TRANSEG_CLIENT_IO_PROGRESS_BAR_H_
#define TRANSEG_CLIENT_IO_PROGRESS_BAR_H_

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <utility>

namespace transeg::client {

class ProgressBar {
 public:
  // `total` is the number of items, or -1 when unknown. `label` prefixes the
  // line (e.g. "upload blackswan").
  ProgressBar(std::string label, int64_t total, std::FILE* out = stderr);

  // Records `items` more done with `bytes` more transferred.
  void Advance(int64_t items, int64_t bytes);
  // Text appended to the line from the next draw on (e.g. frames/s and
  // latency of a live stream); empty for none.
  void SetNote(std::string note) { note_ = std::move(note); }
  // Draws the final line and a newline.
  void Finish();

  // The line as it would be drawn now (exposed for tests).
  std::string Render() const;

 private:
  const std::string label_;
  const int64_t total_;
  std::FILE* const out_;
  const bool interactive_;
  const std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  int64_t done_ = 0;
  int64_t bytes_ = 0;
  std::string note_;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_IO_PROGRESS_BAR_H_
