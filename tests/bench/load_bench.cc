// Load test on loopback (issue 8): N robots at once against one
// transeg-server child process, for a bounded time and a bounded number of
// frames each.
//
// Half the robots upload (UploadSequence, each its own new sequence, frame
// indices 0, 1, 2, ... so every frame is a new durable frame; DAVIS
// blackswan images cycled), paced at --upload_fps (0: as fast as flow
// control allows). The other half stream SegmentLive against a reference
// sequence (blackswan frame 0 and its annotation mask), paced at --live_fps
// like a camera. Each robot has its own Client and stops at --seconds or
// after --max_frames frames.
//
// Baseline in the same run: one robot of each kind alone, one kind at a
// time, for --baseline_seconds; the concurrent phase is reported against it.
// The concurrent phase runs twice: live robots with no bound on their frames
// in flight, then with a client window of --live_max_in_flight frames
// (client/rpc/live_window.h), which drops the camera frames that find it full,
// as `transeg live` does.
//
// Measured: errors (any error is printed and the program exits 1);
// latency per frame (live: frame handed to Write -> its result read;
// upload: the time Write takes, which is where flow-control back-pressure
// shows, and the stream's frames/s); p50 / p99 (nearest rank, pooled over
// the robots of a kind); frames/s per kind; the server's VmRSS before, the
// largest sampled during and after the phases and its VmHWM (read from
// /proc/<pid>/status, so the clients in this process do not count); the
// server's established TCP connections; /proc/loadavg before and after.
//
// This is a plain program, not a Google Benchmark: the figures are of one
// bounded run. Run from the repository root (sample data at ../shared/data or
// $TRANSEG_SAMPLE_DATA; exits 77, skipped, when it is missing).
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/rpc/client.h"
#include "client/rpc/live_window.h"
#include "core/util/status_macros.h"
#include "core/util/temp_dir.h"
#include "tests/bench/bench_sample_data.h"

ABSL_FLAG(int32_t, robots, 16,
          "Concurrent robots: half upload, half stream SegmentLive (odd: the "
          "extra one uploads)");
ABSL_FLAG(double, seconds, 60.0, "Length of the concurrent phase, s");
ABSL_FLAG(double, baseline_seconds, 10.0,
          "Length of each one-robot-alone baseline phase, s");
ABSL_FLAG(int32_t, max_frames, 1000, "Frames per robot and phase, at most");
ABSL_FLAG(double, live_fps, 2.0, "Frames/s each live robot sends");
ABSL_FLAG(int32_t, live_max_in_flight, 2,
          "Window of the live robots in the second concurrent phase: most "
          "frames sent whose result has not come back (more are dropped)");
ABSL_FLAG(double, upload_fps, 10.0,
          "Frames/s each uploading robot sends; 0: as fast as flow control "
          "allows");
ABSL_FLAG(bool, quick, false,
          "Smoke run: 4 robots, 3 s concurrent, 2 s baselines (overrides "
          "--robots, --seconds, --baseline_seconds)");
ABSL_FLAG(std::string, server_binary, TRANSEG_SERVER_BINARY,
          "The transeg-server program to start");

namespace transeg::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string ReadWholeFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

std::string LoadAverage() {
  std::string line = ReadWholeFile("/proc/loadavg");
  while (!line.empty() && line.back() == '\n') line.pop_back();
  return line;
}

// Resident set of a process, kB (/proc/<pid>/status).
struct MemoryKb {
  int64_t rss = 0;  // VmRSS: now.
  int64_t hwm = 0;  // VmHWM: the peak since the process started.
};

// transeg-server as a child process on 127.0.0.1:<free port>, metrics off,
// its store in `dir`, its stderr in dir/server.log.
class ServerProcess {
 public:
  // Starts the program and waits (60 s at most) for its "serving on" line.
  // Errors: INTERNAL when it cannot be spawned, exits, or does not report
  // its address in time (its log quoted).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const fs::path& binary, const fs::path& dir) {
    const fs::path log = dir / "server.log";
    const std::string store = (dir / "store").string();
    std::vector<std::string> args = {
        binary.string(), "--listen=127.0.0.1:0",
        "--metrics_listen=", absl::StrCat("--data_dir=", store)};
    std::vector<char*> argv;
    for (std::string& arg : args) argv.push_back(arg.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, log.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
    pid_t pid = 0;
    const int spawned =
        posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (spawned != 0) {
      return absl::InternalError(absl::StrCat("cannot start ", binary.string(),
                                              ": ", std::strerror(spawned)));
    }
    auto server = std::unique_ptr<ServerProcess>(new ServerProcess(pid));
    // main.cc prints "transeg-server: serving on HOST:PORT (metrics ...".
    const std::string marker = "serving on ";
    const auto start = Clock::now();
    while (SecondsSince(start) < 60.0) {
      const std::string text = ReadWholeFile(log);
      const size_t at = text.find(marker);
      const size_t end = at == std::string::npos
                             ? std::string::npos
                             : text.find(' ', at + marker.size());
      if (end != std::string::npos) {
        server->target_ =
            text.substr(at + marker.size(), end - at - marker.size());
        server->port_ =
            std::stoi(server->target_.substr(server->target_.rfind(':') + 1));
        return server;
      }
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        server->pid_ = 0;
        return absl::InternalError(
            absl::StrCat("transeg-server exited before serving: ", text));
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return absl::InternalError(
        absl::StrCat("transeg-server did not report its address in 60 s: ",
                     ReadWholeFile(log)));
  }

  // Kills the process if Stop was not called (an error path).
  ~ServerProcess() {
    if (pid_ != 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // SIGTERM (the server drains and exits) and waits for it.
  // Errors: INTERNAL unless it exited with status 0.
  absl::Status Stop() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = 0;
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      return absl::InternalError(absl::StrCat(
          "transeg-server did not exit cleanly (wait status ", status, ")"));
    }
    return absl::OkStatus();
  }

  const std::string& target() const { return target_; }

  MemoryKb Memory() const {
    MemoryKb memory;
    std::istringstream status(
        ReadWholeFile(absl::StrCat("/proc/", pid_, "/status")));
    std::string key;
    int64_t value = 0;
    std::string line;
    while (std::getline(status, line)) {
      std::istringstream fields(line);
      if (!(fields >> key >> value)) continue;
      if (key == "VmRSS:") memory.rss = value;
      if (key == "VmHWM:") memory.hwm = value;
    }
    return memory;
  }

  // Established TCP connections whose local port is the server's (state 01
  // in /proc/<pid>/net/tcp and tcp6: gRPC listens on a dual-stack socket),
  // i.e. the client connections it holds.
  int Connections() const {
    const std::string port = absl::StrFormat(":%04X", port_);
    int count = 0;
    for (const char* table_name : {"tcp", "tcp6"}) {
      std::istringstream table(
          ReadWholeFile(absl::StrCat("/proc/", pid_, "/net/", table_name)));
      std::string line;
      std::getline(table, line);  // The header.
      while (std::getline(table, line)) {
        std::istringstream fields(line);
        std::string slot, local, remote, state;
        fields >> slot >> local >> remote >> state;
        if (state == "01" && local.size() > port.size() &&
            local.compare(local.size() - port.size(), port.size(), port) == 0) {
          ++count;
        }
      }
    }
    return count;
  }

 private:
  explicit ServerProcess(pid_t pid) : pid_(pid) {}
  pid_t pid_;
  std::string target_;
  int port_ = 0;
};

// Samples the server's VmRSS and connections every 100 ms while it lives,
// and keeps every 50th VmRSS sample (one per 5 s) to show whether it
// levels off.
class ServerSampler {
 public:
  explicit ServerSampler(const ServerProcess& server)
      : thread_([this, &server] {
          for (int sample = 0; !stop_.load(); ++sample) {
            const int64_t rss = server.Memory().rss;
            const int connections = server.Connections();
            {
              std::lock_guard<std::mutex> lock(mu_);
              max_rss_kb_ = std::max(max_rss_kb_, rss);
              max_connections_ = std::max(max_connections_, connections);
              if (sample % 50 == 0) rss_every_5s_kb_.push_back(rss);
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
          }
        }) {}
  ~ServerSampler() {
    stop_.store(true);
    thread_.join();
  }
  int64_t max_rss_kb() {
    std::lock_guard<std::mutex> lock(mu_);
    return max_rss_kb_;
  }
  int max_connections() {
    std::lock_guard<std::mutex> lock(mu_);
    return max_connections_;
  }
  std::vector<int64_t> rss_every_5s_kb() {
    std::lock_guard<std::mutex> lock(mu_);
    return rss_every_5s_kb_;
  }

 private:
  std::mutex mu_;
  int64_t max_rss_kb_ = 0;
  int max_connections_ = 0;
  std::vector<int64_t> rss_every_5s_kb_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// Bounds of one robot in one phase.
struct RobotLimits {
  double seconds = 0;     // Stops sending after this long.
  int max_frames = 0;     // Or after this many frames.
  double fps = 0;         // Send rate; 0: unpaced.
  int max_in_flight = 0;  // Live: the window (client/rpc/live_window.h); 0: none.
};

// What one robot measured.
struct RobotRun {
  int64_t frames = 0;               // Frames sent and acknowledged.
  double seconds = 0;               // First send -> the call finished.
  std::vector<double> latencies_s;  // One per frame (see the file comment).
  std::vector<std::string> errors;  // Each problem, described.
  // Live: the most frames sent whose result had not come back (server
  // queue + transport buffers + the frame in work), and the frames the
  // window dropped.
  int64_t max_in_flight = 0;
  int64_t dropped = 0;
};

// Sleeps until frame i's slot at `fps` (none when fps is 0).
void WaitForSlot(Clock::time_point start, int i, double fps) {
  if (fps <= 0) return;
  std::this_thread::sleep_until(start +
                                std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(i / fps)));
}

RobotRun RunUploadRobot(client::Client& client, const std::string& sequence_id,
                        const std::vector<std::string>& images,
                        const RobotLimits& limits) {
  RobotRun run;
  std::unique_ptr<client::Client::UploadStream> stream = client.StartUpload();
  const auto start = Clock::now();
  for (int i = 0; i < limits.max_frames && SecondsSince(start) < limits.seconds;
       ++i) {
    WaitForSlot(start, i, limits.fps);
    v1::Frame frame;
    frame.set_sequence_id(sequence_id);
    frame.set_index(i);
    frame.set_image(images[i % images.size()]);
    const auto sent = Clock::now();
    if (!stream->Write(frame)) break;  // Finish says why.
    run.latencies_s.push_back(SecondsSince(sent));
    ++run.frames;
  }
  absl::StatusOr<v1::UploadSummary> summary = stream->Finish();
  run.seconds = SecondsSince(start);
  if (!summary.ok()) {
    run.errors.push_back(absl::StrCat("upload ", sequence_id, ": ",
                                      summary.status().ToString()));
  } else if (summary->frames_stored() != run.frames) {
    run.errors.push_back(absl::StrCat("upload ", sequence_id, ": stored ",
                                      summary->frames_stored(), " of ",
                                      run.frames, " frames"));
  }
  return run;
}

RobotRun RunLiveRobot(client::Client& client, const std::string& session_id,
                      const std::vector<std::string>& images,
                      const RobotLimits& limits) {
  RobotRun run;
  std::unique_ptr<client::Client::LiveStream> stream = client.StartLive();
  // The robot is a camera: a frame that finds the window full is dropped.
  client::LiveWindow window(
      {.max_in_flight = limits.max_in_flight, .drop_when_full = true});
  const auto start = Clock::now();
  std::thread writer([&] {
    bool first = true;
    for (int i = 0;
         i < limits.max_frames && SecondsSince(start) < limits.seconds; ++i) {
      WaitForSlot(start, i, limits.fps);
      const client::LiveWindow::Admission admission = window.Admit(i);
      if (admission == client::LiveWindow::Admission::kDropped) continue;
      if (admission == client::LiveWindow::Admission::kClosed) break;
      v1::LiveFrame message;
      if (first) message.set_reference_sequence_id("reference");
      first = false;
      message.mutable_frame()->set_sequence_id(session_id);
      message.mutable_frame()->set_index(i);
      // Frame 0 is the reference; the live frames are 1..49, cycled.
      message.mutable_frame()->set_image(images[1 + i % (images.size() - 1)]);
      if (!stream->Write(message)) break;  // Finish says why.
    }
    stream->WritesDone();
  });
  v1::FrameSegmentation result;
  while (stream->Read(&result)) {
    absl::StatusOr<double> in_flight = window.Complete(result.index());
    if (!in_flight.ok()) {
      run.errors.push_back(absl::StrCat("live ", session_id, ": ",
                                        in_flight.status().message()));
      stream->Cancel();
      break;
    }
    if (result.labels().png().empty()) {
      run.errors.push_back(absl::StrCat("live ", session_id, ": result ",
                                        result.index(), " has no labels"));
    }
    run.latencies_s.push_back(*in_flight);
    ++run.frames;
  }
  window.Close();
  writer.join();
  const absl::Status finished = stream->Finish();
  run.seconds = SecondsSince(start);
  run.max_in_flight = window.max_in_flight_seen();
  run.dropped = window.dropped();
  if (!finished.ok()) {
    run.errors.push_back(
        absl::StrCat("live ", session_id, ": ", finished.ToString()));
  } else if (run.frames != window.admitted()) {
    run.errors.push_back(absl::StrCat("live ", session_id, ": ", run.frames,
                                      " results for ", window.admitted(),
                                      " frames"));
  }
  return run;
}

// A client of its own for robot `robot`. Each robot is its own machine, so
// it gets its own TCP connection: gRPC shares one connection between
// channels with equal arguments (the global subchannel pool), and a receive
// limit that differs by `robot` bytes makes the arguments differ.
std::unique_ptr<client::Client> ConnectRobot(const std::string& target,
                                             int robot) {
  client::ClientOptions options;
  options.max_receive_bytes += robot;
  return client::Client::Connect(target, options);
}

// One phase: `uploaders` + `live` robots started together.
struct PhaseResult {
  std::string name;
  std::vector<RobotRun> upload;
  std::vector<RobotRun> live;
};

// `live_window`: the live robots' max_in_flight (0: no bound).
PhaseResult RunPhase(const std::string& name, const std::string& target,
                     int uploaders, int live, double seconds, int live_window,
                     const std::vector<std::string>& images) {
  PhaseResult phase;
  phase.name = name;
  phase.upload.resize(uploaders);
  phase.live.resize(live);
  const int max_frames = absl::GetFlag(FLAGS_max_frames);
  const RobotLimits upload_limits{seconds, max_frames,
                                  absl::GetFlag(FLAGS_upload_fps), 0};
  const RobotLimits live_limits{seconds, max_frames,
                                absl::GetFlag(FLAGS_live_fps), live_window};
  std::vector<std::thread> robots;
  for (int r = 0; r < uploaders; ++r) {
    robots.emplace_back([&, r] {
      auto client = ConnectRobot(target, r);
      phase.upload[r] = RunUploadRobot(
          *client, absl::StrCat(name, "-upload-", r), images, upload_limits);
    });
  }
  for (int r = 0; r < live; ++r) {
    robots.emplace_back([&, r] {
      auto client = ConnectRobot(target, uploaders + r);
      phase.live[r] = RunLiveRobot(*client, absl::StrCat(name, "-live-", r),
                                   images, live_limits);
    });
  }
  for (std::thread& robot : robots) robot.join();
  return phase;
}

// Pooled figures of one kind of robot in one phase.
struct KindFigures {
  int robots = 0;
  int64_t frames = 0;
  double seconds = 0;       // The longest robot's run (send -> call done).
  double frames_per_s = 0;  // All robots of the kind together, over seconds.
  double p50_ms = 0;
  double p99_ms = 0;
  int64_t max_in_flight = 0;  // The largest of the robots' max_in_flight.
  int64_t dropped = 0;
  int errors = 0;
};

KindFigures Summarise(const std::vector<RobotRun>& runs) {
  KindFigures figures;
  figures.robots = static_cast<int>(runs.size());
  std::vector<double> latencies;
  for (const RobotRun& run : runs) {
    figures.frames += run.frames;
    figures.seconds = std::max(figures.seconds, run.seconds);
    figures.max_in_flight = std::max(figures.max_in_flight, run.max_in_flight);
    figures.dropped += run.dropped;
    figures.errors += static_cast<int>(run.errors.size());
    latencies.insert(latencies.end(), run.latencies_s.begin(),
                     run.latencies_s.end());
    for (const std::string& error : run.errors) {
      std::fprintf(stderr, "ERROR: %s\n", error.c_str());
    }
  }
  figures.frames_per_s =
      figures.seconds > 0 ? figures.frames / figures.seconds : 0;
  figures.p50_ms = Quantile(latencies, 0.5) * 1e3;
  figures.p99_ms = Quantile(latencies, 0.99) * 1e3;
  return figures;
}

void PrintRow(const std::string& phase, const std::string& kind,
              const KindFigures& f, const KindFigures& alone) {
  const double per_robot = f.robots > 0 ? f.frames_per_s / f.robots : 0;
  const double alone_rate = alone.robots > 0 ? alone.frames_per_s : 0;
  // Uploads have no window: nothing is dropped, Write blocks instead.
  const bool live = kind == "live";
  std::printf(
      "| %s | %s | %d | %lld | %s | %s | %.1f | %.2f | %.2f (%.2fx) | "
      "%.1f / %.1f (%.2fx) | %d |\n",
      phase.c_str(), kind.c_str(), f.robots, static_cast<long long>(f.frames),
      live ? absl::StrCat(f.dropped).c_str() : "-",
      live ? absl::StrCat(f.max_in_flight).c_str() : "-", f.seconds,
      f.frames_per_s, per_robot, alone_rate > 0 ? per_robot / alone_rate : 0,
      f.p50_ms, f.p99_ms, alone.p50_ms > 0 ? f.p50_ms / alone.p50_ms : 0,
      f.errors);
}

std::string Mib(int64_t kb) { return absl::StrFormat("%.1f MiB", kb / 1024.0); }

// Uploads the reference sequence (frame 0) and its annotation mask.
absl::Status PrepareReference(const std::string& target,
                              const std::vector<std::string>& images) {
  auto client = client::Client::Connect(target);
  auto upload = client->StartUpload();
  v1::Frame frame;
  frame.set_sequence_id("reference");
  frame.set_index(0);
  frame.set_image(images[0]);
  upload->Write(frame);
  TRANSEG_ASSIGN_OR_RETURN(v1::UploadSummary summary, upload->Finish());
  if (summary.frames_stored() != 1) {
    return absl::InternalError("the reference frame was not stored");
  }
  auto masks = client->StartSubmitMasks();
  v1::Mask mask;
  mask.set_sequence_id("reference");
  mask.set_index(0);
  mask.mutable_labels()->set_width(854);
  mask.mutable_labels()->set_height(480);
  mask.mutable_labels()->set_png(ReadBytesOrExit(BlackswanMaskPath(0)));
  mask.set_ontology("davis");
  masks->Write(mask);
  return masks->Finish().status();
}

int Run() {
  if (!fs::exists(BlackswanFramePath(0))) {
    std::fprintf(stderr, "skipped: no sample data at %s\n",
                 SampleDataDir().string().c_str());
    return 77;
  }
  const bool quick = absl::GetFlag(FLAGS_quick);
  const int robots = quick ? 4 : absl::GetFlag(FLAGS_robots);
  const double seconds = quick ? 3.0 : absl::GetFlag(FLAGS_seconds);
  const double baseline_seconds =
      quick ? 2.0 : absl::GetFlag(FLAGS_baseline_seconds);
  const int live_robots = robots / 2;
  const int upload_robots = robots - live_robots;

  std::vector<std::string> images;
  for (int t = 0; t < kBlackswanFrames; ++t) {
    images.push_back(ReadBytesOrExit(BlackswanFramePath(t)));
  }
  absl::StatusOr<std::unique_ptr<TempDir>> dir =
      TempDir::Create("transeg_load_bench_");
  if (!dir.ok()) {
    std::fprintf(stderr, "%s\n", dir.status().ToString().c_str());
    return 1;
  }
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      ServerProcess::Start(absl::GetFlag(FLAGS_server_binary), (*dir)->path());
  if (!server.ok()) {
    std::fprintf(stderr, "%s\n", server.status().ToString().c_str());
    return 1;
  }
  const std::string& target = (*server)->target();
  if (absl::Status prepared = PrepareReference(target, images);
      !prepared.ok()) {
    std::fprintf(stderr, "ERROR: reference: %s\n", prepared.ToString().c_str());
    return 1;
  }

  const std::string load_before = LoadAverage();
  const MemoryKb before = (*server)->Memory();
  const int window = absl::GetFlag(FLAGS_live_max_in_flight);
  const std::string windowed_name = absl::StrCat("concurrent, window ", window);
  PhaseResult upload_alone, live_alone, concurrent, windowed;
  int64_t peak_rss_kb = 0;
  int max_connections = 0;
  std::vector<int64_t> rss_series_kb;
  {
    ServerSampler sampler(**server);
    upload_alone = RunPhase("alone", target, 1, 0, baseline_seconds, 0, images);
    live_alone = RunPhase("alone", target, 0, 1, baseline_seconds, 0, images);
    concurrent = RunPhase("concurrent", target, upload_robots, live_robots,
                          seconds, 0, images);
    windowed = RunPhase("windowed", target, upload_robots, live_robots, seconds,
                        window, images);
    // The server after its clients have gone.
    std::this_thread::sleep_for(std::chrono::seconds(1));
    peak_rss_kb = sampler.max_rss_kb();
    max_connections = sampler.max_connections();
    rss_series_kb = sampler.rss_every_5s_kb();
  }
  const MemoryKb after = (*server)->Memory();
  const std::string load_after = LoadAverage();

  const KindFigures up1 = Summarise(upload_alone.upload);
  const KindFigures live1 = Summarise(live_alone.live);
  const KindFigures upn = Summarise(concurrent.upload);
  const KindFigures liven = Summarise(concurrent.live);
  const KindFigures upw = Summarise(windowed.upload);
  const KindFigures livew = Summarise(windowed.live);

  std::printf(
      "load_bench: %d robots (%d upload at %.1f frames/s, %d live at %.1f "
      "frames/s), %.1f s concurrent, %.1f s baselines, <= %d frames per "
      "robot; second concurrent phase with a live window of %d\n",
      robots, upload_robots, absl::GetFlag(FLAGS_upload_fps), live_robots,
      absl::GetFlag(FLAGS_live_fps), seconds, baseline_seconds,
      absl::GetFlag(FLAGS_max_frames), window);
  std::printf("loadavg before: %s\nloadavg after:  %s\n", load_before.c_str(),
              load_after.c_str());
  std::printf(
      "\n| phase | kind | robots | frames | dropped | most in flight | s | "
      "frames/s (all) | frames/s per robot (vs alone) | latency p50 / p99 ms "
      "(p50 vs alone) | errors |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|\n");
  PrintRow("alone", "upload", up1, up1);
  PrintRow("alone", "live", live1, live1);
  PrintRow("concurrent", "upload", upn, up1);
  PrintRow("concurrent", "live", liven, live1);
  PrintRow(windowed_name, "upload", upw, up1);
  PrintRow(windowed_name, "live", livew, live1);
  std::printf(
      "\nserver VmRSS: before %s, largest sampled (100 ms) %s, after %s; "
      "VmHWM %s\nserver established connections, most at once: %d\n",
      Mib(before.rss).c_str(), Mib(peak_rss_kb).c_str(), Mib(after.rss).c_str(),
      Mib(after.hwm).c_str(), max_connections);

  std::printf("server VmRSS every 5 s from the first baseline, MiB:");
  for (int64_t kb : rss_series_kb) std::printf(" %.0f", kb / 1024.0);
  std::printf("\n");

  const absl::Status stopped = (*server)->Stop();
  if (!stopped.ok()) {
    std::fprintf(stderr, "ERROR: %s\n", stopped.ToString().c_str());
  }
  const int errors = up1.errors + live1.errors + upn.errors + liven.errors +
                     upw.errors + livew.errors;
  if (errors > 0 || !stopped.ok()) {
    std::fprintf(stderr, "load_bench: %d errors\n", errors);
    return 1;
  }
  return 0;
}

}  // namespace
}  // namespace transeg::bench

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "load_bench [--robots=16] [--seconds=60] [--quick]  (from the "
      "repository root)");
  absl::ParseCommandLine(argc, argv);
  return transeg::bench::Run();
}
