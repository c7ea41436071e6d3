// `transeg live`: streams a video, a folder of frames or a camera to
// SegmentLive as a robot would, writes the returned id PNGs, and shows the
// throughput (frames/s) and latency (send to result) on a progress line,
// with a summary at the end. Frames of a folder are sent byte for byte (PNG
// stays PNG, so results are deterministic); video and camera frames are
// JPEG q95 (client/io/frame_source.h). At most --max-in-flight frames await
// their result (client/rpc/live_window.h): a camera or --fps source drops the
// frames that find the window full, so the latency stays bounded under
// load; a file source waits. Ctrl-C stops sending; the frames already sent
// are still received and counted.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/connection.h"
#include "client/io/frame_source.h"
#include "client/io/progress_bar.h"
#include "client/rpc/live_window.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

std::atomic<bool> g_interrupted{false};

void OnInterrupt(int /*signal*/) { g_interrupted = true; }

// The q-quantile (0..1) of `values` by the nearest-rank rule; 0 when empty.
double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const size_t rank = static_cast<size_t>(
      std::max(1.0, std::ceil(q * static_cast<double>(values.size()))));
  return values[std::min(rank, values.size()) - 1];
}

// The sending half: reads the source and writes frames until it ends, the
// stream breaks, --max-frames frames were taken from the source or Ctrl-C;
// then half-closes. Each frame first asks the window for a place
// (client/rpc/live_window.h): a real-time source drops the frames that find it
// full, a recorded one waits.
class Sender {
 public:
  // `fps` > 0 paces the frames like a camera (at most fps a second).
  Sender(FrameSource& source, Client::LiveStream& stream, LiveWindow& window,
         v1::LiveFrame first_fields, int64_t max_frames, double fps)
      : source_(source),
        stream_(stream),
        window_(window),
        first_fields_(std::move(first_fields)),
        max_frames_(max_frames),
        fps_(fps) {}

  void Run() {
    absl::Status status = Send();
    stream_.WritesDone();
    absl::MutexLock lock(&mu_);
    status_ = status;
  }

  // The source's error, if reading it failed. Call after Run returned.
  absl::Status status() {
    absl::MutexLock lock(&mu_);
    return status_;
  }
  int64_t bytes_sent() const { return bytes_sent_.load(); }

 private:
  absl::Status Send() {
    const auto start = Clock::now();
    bool first = true;
    for (int64_t taken = 0; max_frames_ <= 0 || taken < max_frames_; ++taken) {
      if (fps_ > 0) {
        std::this_thread::sleep_until(
            start + std::chrono::duration_cast<Clock::duration>(
                        std::chrono::duration<double>(taken / fps_)));
      }
      if (g_interrupted) return absl::OkStatus();
      SourceFrame frame;
      TRANSEG_ASSIGN_OR_RETURN(const bool more, source_.Next(&frame));
      if (!more) return absl::OkStatus();
      switch (window_.Admit(frame.index)) {
        case LiveWindow::Admission::kSend:
          break;
        case LiveWindow::Admission::kDropped:
          continue;  // Not encoded: a dropped frame costs no CPU.
        case LiveWindow::Admission::kClosed:
          return absl::OkStatus();  // The call ended; Finish says why.
      }
      v1::LiveFrame message;
      if (first) message = first_fields_;
      first = false;
      message.mutable_frame()->set_sequence_id(
          first_fields_.frame().sequence_id());
      message.mutable_frame()->set_index(frame.index);
      message.mutable_frame()->set_capture_time_ns(frame.capture_time_ns);
      TRANSEG_ASSIGN_OR_RETURN(*message.mutable_frame()->mutable_image(),
                               source_.ReadEncoded());
      bytes_sent_ += static_cast<int64_t>(message.frame().image().size());
      // May also block while the server's queue is full.
      if (!stream_.Write(message)) return absl::OkStatus();  // Finish says.
    }
    return absl::OkStatus();
  }

  FrameSource& source_;
  Client::LiveStream& stream_;
  LiveWindow& window_;
  const v1::LiveFrame first_fields_;
  const int64_t max_frames_;
  const double fps_;
  std::atomic<int64_t> bytes_sent_{0};
  absl::Mutex mu_;
  absl::Status status_ ABSL_GUARDED_BY(mu_);
};

absl::Status Live(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string reference,
                           line.Require("reference"));
  const bool camera = line.Has("camera");
  if (camera == (line.positional().size() == 1) ||
      line.positional().size() > 1) {
    return absl::InvalidArgumentError(
        "expects exactly one VIDEO or DIR argument, or --camera N");
  }
  TRANSEG_ASSIGN_OR_RETURN(const int64_t max_frames,
                           line.GetInt("max-frames", 0));
  TRANSEG_ASSIGN_OR_RETURN(const double fps, line.GetDouble("fps", 0));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t max_in_flight,
                           line.GetInt("max-in-flight", 2));
  if (max_in_flight < 0 || max_in_flight > 1024) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--max-in-flight ", max_in_flight, " must be in [0, 1024]"));
  }
  if (fps < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("--fps ", fps, " must be >= 0"));
  }
  std::unique_ptr<FrameSource> source;
  if (camera) {
    TRANSEG_ASSIGN_OR_RETURN(const int64_t device, line.GetInt("camera", 0));
    TRANSEG_ASSIGN_OR_RETURN(source,
                             OpenCameraSource(static_cast<int>(device)));
  } else {
    TRANSEG_ASSIGN_OR_RETURN(source,
                             OpenFrameSource(line.positional().front()));
  }
  const fs::path out_dir = line.Get("out");
  if (!out_dir.empty()) TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(out_dir));
  TRANSEG_ASSIGN_OR_RETURN(Connection connection, OpenConnection(line));

  v1::LiveFrame first_fields;
  first_fields.set_reference_sequence_id(reference);
  first_fields.set_model(line.Get("model"));
  first_fields.mutable_frame()->set_sequence_id(line.Get("sequence", "live"));
  std::unique_ptr<Client::LiveStream> stream = connection.client->StartLive();
  // A camera, or frames paced like one, cannot wait for a place.
  LiveWindow window({.max_in_flight = static_cast<int>(max_in_flight),
                     .drop_when_full = camera || fps > 0});
  Sender sender(*source, *stream, window, first_fields, max_frames, fps);
  g_interrupted = false;
  // Ctrl-C ends the stream cleanly; the previous handler (an embedded
  // server's drain) comes back after it.
  const auto previous_interrupt = std::signal(SIGINT, OnInterrupt);
  std::thread sending([&sender] { sender.Run(); });

  const int64_t total = max_frames > 0 && source->size() >= 0
                            ? std::min(max_frames, source->size())
                            : (max_frames > 0 ? max_frames : source->size());
  std::unique_ptr<ProgressBar> bar;
  if (!line.Has("no-progress")) {
    bar =
        std::make_unique<ProgressBar>(absl::StrCat("live ", reference), total);
  }
  const auto start = Clock::now();
  std::vector<double> latencies;
  std::vector<double> server_seconds;
  double confidence_sum = 0;
  std::string model;
  absl::Status local;  // A failure here (writing a PNG) cancels the call.
  v1::FrameSegmentation result;
  int64_t bytes_shown = 0;
  while (stream->Read(&result)) {
    absl::StatusOr<double> in_flight = window.Complete(result.index());
    if (!in_flight.ok()) {
      local.Update(absl::InternalError(absl::StrCat(
          "the server answered out of order: ", in_flight.status().message())));
      stream->Cancel();
      continue;
    }
    latencies.push_back(*in_flight);
    server_seconds.push_back(result.seconds());
    confidence_sum += result.confidence();
    model = result.model();
    if (!out_dir.empty() && local.ok()) {
      local = io::WriteFileBytes(
          out_dir / absl::StrFormat("%06d.png", result.index()),
          result.labels().png());
      if (!local.ok()) stream->Cancel();
    }
    if (bar != nullptr) {
      const double elapsed =
          std::chrono::duration<double>(Clock::now() - start).count();
      bar->SetNote(
          absl::StrFormat("%.1f frames/s  latency %.0f ms  dropped %lld",
                          latencies.size() / elapsed,
                          latencies.empty() ? 0.0 : latencies.back() * 1e3,
                          static_cast<long long>(window.dropped())));
      const int64_t bytes = sender.bytes_sent();
      bar->Advance(1, bytes - bytes_shown);
      bytes_shown = bytes;
    }
  }
  // The server has ended the call, so a blocked Write has returned; a
  // sender waiting for a place gets none.
  window.Close();
  sending.join();
  const absl::Status status = stream->Finish();
  std::signal(SIGINT, previous_interrupt);
  if (bar != nullptr) bar->Finish();
  TRANSEG_RETURN_IF_ERROR(local);
  TRANSEG_RETURN_IF_ERROR(sender.status());
  TRANSEG_RETURN_IF_ERROR(status);
  const double elapsed =
      std::chrono::duration<double>(Clock::now() - start).count();
  const size_t frames = server_seconds.size();
  std::printf(
      "live %s from reference %s (model %s): %zu frames in %.2f s, %.2f "
      "frames/s, %.1f MB sent; latency send-to-result p50 %.1f ms, p99 %.1f "
      "ms; server time per frame p50 %.1f ms; mean confidence %.4f; %lld "
      "dropped (most in flight %lld, window %s)%s\n",
      first_fields.frame().sequence_id().c_str(), reference.c_str(),
      model.empty() ? "-" : model.c_str(), frames, elapsed,
      elapsed > 0 ? frames / elapsed : 0.0, sender.bytes_sent() / 1e6,
      Quantile(latencies, 0.5) * 1e3, Quantile(latencies, 0.99) * 1e3,
      Quantile(server_seconds, 0.5) * 1e3,
      frames > 0 ? confidence_sum / frames : 0.0,
      static_cast<long long>(window.dropped()),
      static_cast<long long>(window.max_in_flight_seen()),
      max_in_flight > 0 ? absl::StrCat(max_in_flight).c_str() : "unbounded",
      g_interrupted ? " (interrupted)" : "");
  if (!out_dir.empty()) {
    std::printf("label PNGs (ids) in %s\n", out_dir.string().c_str());
  }
  return absl::OkStatus();
}

}  // namespace

int RunLive(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "live",
      "(VIDEO|DIR|--camera N) --reference SEQUENCE [--model NAME] "
      "[--sequence NAME] [--out DIR] [--max-frames N] [--fps F] "
      "[--max-in-flight N] [--no-progress]",
      {
          {"reference", "SEQUENCE",
           "stored sequence whose annotated frames are the context"},
          {"camera", "N", "read camera N (cv::VideoCapture) instead of a file"},
          {"model", "NAME", "model of the server (default builtin)"},
          {"sequence", "NAME", "name of the live stream (default live)"},
          {"out", "DIR", "write each result as DIR/<index 6 digits>.png (ids)"},
          {"max-frames", "N",
           "stop after taking N frames from the source, sent or dropped "
           "(default: all / forever)"},
          {"fps", "F",
           "send at most F frames a second, as a camera (default: as fast "
           "as the server takes them)"},
          {"max-in-flight", "N",
           "most frames sent whose result has not come back (default 2; 0: "
           "no bound). A camera or --fps source drops the frames that find "
           "the window full, so latency stays bounded; a file source waits"},
          {"no-progress", "", "do not draw the progress line"},
      }};
  return RunCommand(spec, args, Live);
}

}  // namespace transeg::client
