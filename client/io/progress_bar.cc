#include "client/io/progress_bar.h"

#include <unistd.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace transeg::client {
namespace {

std::string FormatSeconds(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds + 0.5);
  return absl::StrFormat("%02d:%02d", s / 60, s % 60);
}

}  // namespace

ProgressBar::ProgressBar(std::string label, int64_t total, std::FILE* out)
    : label_(std::move(label)),
      total_(total),
      out_(out),
      interactive_(::isatty(::fileno(out)) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {
  // What the command printed before the bar must appear before it, also
  // when stdout is a pipe (fully buffered) and the bar goes to stderr.
  std::fflush(stdout);
}

std::string ProgressBar::Render() const {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_)
          .count();
  const double mb_per_s = elapsed > 0 ? bytes_ / 1e6 / elapsed : 0.0;
  std::string line = label_;
  if (total_ > 0) {
    constexpr int kWidth = 24;
    const int filled =
        static_cast<int>(kWidth * std::min<int64_t>(done_, total_) / total_);
    absl::StrAppend(&line, " [", std::string(filled, '#'),
                    std::string(kWidth - filled, ' '), "] ", done_, "/", total_,
                    " frames");
  } else {
    absl::StrAppend(&line, " ", done_, " frames");
  }
  absl::StrAppendFormat(&line, "  %.1f MB/s", mb_per_s);
  if (total_ > 0 && done_ > 0 && done_ < total_) {
    absl::StrAppend(&line, "  ETA ",
                    FormatSeconds(elapsed / done_ * (total_ - done_)));
  } else {
    absl::StrAppend(&line, "  ", FormatSeconds(elapsed));
  }
  if (!note_.empty()) absl::StrAppend(&line, "  ", note_);
  return line;
}

void ProgressBar::Advance(int64_t items, int64_t bytes) {
  done_ += items;
  bytes_ += bytes;
  if (!interactive_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  std::fprintf(out_, "\r%s\x1b[K", Render().c_str());
  std::fflush(out_);
}

void ProgressBar::Finish() {
  std::fprintf(out_, interactive_ ? "\r%s\x1b[K\n" : "%s\n", Render().c_str());
  std::fflush(out_);
}

}  // namespace transeg::client
