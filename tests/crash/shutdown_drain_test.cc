// SIGTERM drains a real transeg-server process, whatever threads the
// libraries in it started: health says NOT_SERVING first, calls in flight
// finish (or end UNAVAILABLE / CANCELLED once the drain deadline passes),
// and the process exits 0 with every acknowledged frame stored.
//
// Each test runs in three machine states:
// - "OpenBLAS-like": LD_PRELOAD of openblas_like.so, a library that starts
//   a thread in its constructor with no signal blocked and has 60 KiB of
//   static TLS, as OpenBLAS-pthread does. A server that only blocks signals
//   in main and sigwaits fails here (the kernel hands SIGTERM to that
//   thread, default action), and so did /metrics on civetweb's 100 KiB
//   worker stacks.
// - "system BLAS": whatever libblas.so.3 is here (OpenBLAS-pthread where
//   deploy/install-deps.sh ran: CI's state, and every machine with Debian's
//   numpy or torch).
// - "reference BLAS": LD_LIBRARY_PATH at Debian's reference BLAS and
//   LAPACK, so the other alternative stays covered; the test checks the
//   server mapped it.
#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "client/rpc/client.h"
#include "core/io/file.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/crash/child_process.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::crash {
namespace {

namespace fs = std::filesystem;
using ::testing::AnyOf;

constexpr char kReferenceBlas[] = "/usr/lib/x86_64-linux-gnu/blas";
constexpr char kReferenceLapack[] = "/usr/lib/x86_64-linux-gnu/lapack";

enum class MachineState { kOpenBlasLike, kSystemBlas, kReferenceBlas };

std::string Name(const ::testing::TestParamInfo<MachineState>& info) {
  switch (info.param) {
    case MachineState::kOpenBlasLike:
      return "OpenBlasLike";
    case MachineState::kSystemBlas:
      return "SystemBlas";
    case MachineState::kReferenceBlas:
      return "ReferenceBlas";
  }
  return "Unknown";
}

// Watches the whole server's health ("") until the stream ends, keeping
// when it was told NOT_SERVING. The constructor returns once the server has
// answered the Watch (the stream is then a call in flight on the server).
class HealthWatch {
 public:
  explicit HealthWatch(const std::shared_ptr<grpc::Channel>& channel)
      : stub_(grpc::health::v1::Health::NewStub(channel)) {
    thread_ = std::thread([this] {
      grpc::health::v1::HealthCheckRequest request;
      auto reader = stub_->Watch(&context_, request);
      grpc::health::v1::HealthCheckResponse response;
      while (reader->Read(&response)) {
        std::lock_guard<std::mutex> lock(mu_);
        answered_ = true;
        if (response.status() ==
            grpc::health::v1::HealthCheckResponse::NOT_SERVING) {
          not_serving_at_ = absl::Now();
        }
      }
      reader->Finish().IgnoreError();
      std::lock_guard<std::mutex> lock(mu_);
      answered_ = true;  // or refused: either way, no longer waiting
    });
    for (int i = 0; i < 1000; ++i) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (answered_) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  ~HealthWatch() { Stop(); }

  // Ends the Watch (the stream is a call in flight: a drain waits for it
  // until its deadline, as for any call).
  void Stop() {
    context_.TryCancel();
    if (thread_.joinable()) thread_.join();
  }

  // When NOT_SERVING was first or last reported (InfiniteFuture: never).
  absl::Time not_serving_at() {
    std::lock_guard<std::mutex> lock(mu_);
    return not_serving_at_;
  }

  // Waits up to `timeout` for NOT_SERVING; true when it came.
  bool AwaitNotServing(absl::Duration timeout) {
    const absl::Time deadline = absl::Now() + timeout;
    while (absl::Now() < deadline) {
      if (not_serving_at() != absl::InfiniteFuture()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

 private:
  std::unique_ptr<grpc::health::v1::Health::Stub> stub_;
  grpc::ClientContext context_;
  std::mutex mu_;
  bool answered_ = false;
  absl::Time not_serving_at_ = absl::InfiniteFuture();
  std::thread thread_;
};

class ShutdownDrainTest : public ::testing::TestWithParam<MachineState> {
 protected:
  void SetUp() override {
    if (GetParam() == MachineState::kReferenceBlas &&
        !fs::exists(fs::path(kReferenceBlas) / "libblas.so.3")) {
      GTEST_SKIP() << "Debian's reference BLAS (libblas3) is not installed";
    }
  }

  ServerProcess::Options Options(double grace_seconds) const {
    ServerProcess::Options options;
    options.binary = TRANSEG_SERVER_BINARY;
    options.data_dir = dir_.path() / "store";
    options.socket = dir_.path() / "grpc.sock";
    options.log = dir_.path() / "server.log";
    options.services = "labelling,segmentation";
    options.flags = {absl::StrCat("--shutdown_grace_seconds=", grace_seconds)};
    switch (GetParam()) {
      case MachineState::kOpenBlasLike: {
        // ASan wants its runtime first; the preload comes before it.
        const char* asan = std::getenv("ASAN_OPTIONS");
        options.environment = {
            absl::StrCat("LD_PRELOAD=", TRANSEG_OPENBLAS_LIKE_LIBRARY),
            absl::StrCat("ASAN_OPTIONS=", asan != nullptr ? asan : "",
                         ":verify_asan_link_order=0")};
      } break;
      case MachineState::kSystemBlas:
        break;
      case MachineState::kReferenceBlas:
        options.environment = {absl::StrCat("LD_LIBRARY_PATH=", kReferenceBlas,
                                            ":", kReferenceLapack)};
        break;
    }
    return options;
  }

  // Starts the server in this test's machine state and, for the reference
  // BLAS, checks that the server really mapped it.
  void Start(double grace_seconds) {
    absl::StatusOr<std::unique_ptr<ServerProcess>> server =
        ServerProcess::Start(Options(grace_seconds));
    ASSERT_TRUE(server.ok()) << server.status() << Log();
    server_ = *std::move(server);
    client_ = client::Client::Connect(server_->target());
    if (GetParam() == MachineState::kReferenceBlas) {
      std::ifstream maps(absl::StrCat("/proc/", server_->pid(), "/maps"));
      const std::string text((std::istreambuf_iterator<char>(maps)),
                             std::istreambuf_iterator<char>());
      EXPECT_NE(text.find(absl::StrCat(kReferenceBlas, "/libblas.so")),
                std::string::npos)
          << "the server did not map the reference BLAS";
    }
  }

  std::string Log() const {
    std::ifstream in(dir_.path() / "server.log");
    return absl::StrCat("\nserver log:\n",
                        std::string((std::istreambuf_iterator<char>(in)),
                                    std::istreambuf_iterator<char>()));
  }

  testing::ScopedTempDir dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<client::Client> client_;
};

TEST_P(ShutdownDrainTest, SigtermDuringAnUploadLetsItFinish) {
  ASSERT_NO_FATAL_FAILURE(Start(/*grace_seconds=*/20));
  HealthWatch health(client_->channel());
  constexpr int kFrames = 12;
  // Frame i of the upload (and of its retry, byte for byte).
  auto frame = [](int i) {
    return server::MakeFrame("drive", i, testing::NoiseJpeg(64, 48, i));
  };
  std::unique_ptr<client::Client::UploadStream> upload = client_->StartUpload();
  for (int i = 0; i < kFrames / 2; ++i) {
    ASSERT_TRUE(upload->Write(frame(i)));
  }
  // The upload is a call in flight on the server once a frame is stored.
  for (int i = 0; i < 1000; ++i) {
    absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("drive");
    if (info.ok() && info->frame_count() > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(server_->Signal(SIGTERM).ok());
  const absl::Time signalled = absl::Now();
  // Load balancers are told first, while the upload is still open.
  ASSERT_TRUE(health.AwaitNotServing(absl::Seconds(10)))
      << "health never said NOT_SERVING" << Log();
  health.Stop();
  for (int i = kFrames / 2; i < kFrames; ++i) {
    ASSERT_TRUE(upload->Write(frame(i))) << "frame " << i << Log();
  }
  // The call completes on the server. gRPC then closes the connection as
  // soon as the drained server's last call has sent its status, and a
  // client that writes just then (gRPC's BDP ping, sent on the reply) can
  // fail its stream UNAVAILABLE "Broken pipe" before it reads that status:
  // measured in 6 of 235 runs of the three machine states beside
  // crash_test and replicas_test, and in none of 117 with the client's BDP
  // probe off (gRPC 1.51). Nothing is lost: such a client retries, and the
  // retry below finds every frame stored.
  absl::StatusOr<v1::UploadSummary> summary = upload->Finish();
  const bool retry = !summary.ok();
  if (retry) {
    ASSERT_EQ(summary.status().code(), absl::StatusCode::kUnavailable)
        << summary.status() << Log();
  } else {
    EXPECT_EQ(summary->frames_stored(), kFrames);
  }
  absl::StatusOr<int> code = server_->Wait(absl::Seconds(30));
  ASSERT_TRUE(code.ok()) << code.status() << Log();
  EXPECT_EQ(*code, 0) << "transeg-server exited " << *code << " on SIGTERM"
                      << Log();
  EXPECT_LT(absl::Now() - signalled, absl::Seconds(20))
      << "the drain waited for its deadline with no call open";

  // Every acknowledged frame is there after a restart.
  ASSERT_NO_FATAL_FAILURE(Start(/*grace_seconds=*/5));
  absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("drive");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count(), kFrames);
  if (retry) {
    std::unique_ptr<client::Client::UploadStream> again =
        client_->StartUpload();
    for (int i = 0; i < kFrames; ++i) {
      ASSERT_TRUE(again->Write(frame(i)));
    }
    absl::StatusOr<v1::UploadSummary> retried = again->Finish();
    ASSERT_TRUE(retried.ok()) << retried.status();
    EXPECT_EQ(retried->frames_stored(), 0);
    EXPECT_EQ(retried->frames_already_present(), kFrames);
  }
}

TEST_P(ShutdownDrainTest, SigtermDuringAPropagateEndsItByTheDeadline) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  constexpr double kGraceSeconds = 1.0;
  ASSERT_NO_FATAL_FAILURE(Start(kGraceSeconds));
  constexpr int kFrames = 30;
  const fs::path frames = data / "davis2016/JPEGImages/480p/blackswan";
  std::unique_ptr<client::Client::UploadStream> upload = client_->StartUpload();
  for (int i = 0; i < kFrames; ++i) {
    absl::StatusOr<std::string> bytes =
        io::ReadFileBytes(frames / absl::StrFormat("%05d.jpg", i));
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    ASSERT_TRUE(
        upload->Write(server::MakeFrame("blackswan", i, *std::move(bytes))));
  }
  ASSERT_TRUE(upload->Finish().ok());
  absl::StatusOr<std::string> mask = io::ReadFileBytes(
      data / "davis2016/Annotations/480p/blackswan/00000.png");
  ASSERT_TRUE(mask.ok()) << mask.status();
  std::unique_ptr<client::Client::MaskStream> masks =
      client_->StartSubmitMasks();
  v1::Mask keyframe;
  keyframe.set_sequence_id("blackswan");
  keyframe.set_index(0);
  keyframe.set_ontology("davis");
  keyframe.set_annotator("drain-test");
  keyframe.mutable_labels()->set_width(854);
  keyframe.mutable_labels()->set_height(480);
  keyframe.mutable_labels()->set_png(*mask);
  ASSERT_TRUE(masks->Write(keyframe));
  ASSERT_TRUE(masks->Finish().ok());

  HealthWatch health(client_->channel());
  v1::PropagateRequest request;
  request.set_sequence_id("blackswan");
  std::atomic<int> results{0};
  absl::Time signalled = absl::InfiniteFuture();
  const absl::Status status =
      client_->Propagate(request, [&](v1::FrameSegmentation&) {
        if (++results == 1) {
          EXPECT_TRUE(server_->Signal(SIGTERM).ok());
          signalled = absl::Now();
        }
        return true;
      });
  const absl::Time ended = absl::Now();
  ASSERT_NE(signalled, absl::InfiniteFuture()) << status << Log();
  // Cut off at the deadline (UNAVAILABLE or CANCELLED), unless it was done.
  EXPECT_THAT(status.code(),
              AnyOf(absl::StatusCode::kOk, absl::StatusCode::kUnavailable,
                    absl::StatusCode::kCancelled))
      << status;
  if (status.ok()) {
    EXPECT_EQ(results, kFrames);
  }
  EXPECT_LT(ended - signalled, absl::Seconds(kGraceSeconds + 5))
      << "the call outlived the drain deadline" << Log();
  EXPECT_LE(health.not_serving_at(), ended)
      << "health did not say NOT_SERVING before the call ended";
  absl::StatusOr<int> code = server_->Wait(absl::Seconds(30));
  ASSERT_TRUE(code.ok()) << code.status() << Log();
  EXPECT_EQ(*code, 0) << "transeg-server exited " << *code << " on SIGTERM"
                      << Log();
}

TEST_P(ShutdownDrainTest, SighupReloadsWithoutStopping) {
  ASSERT_NO_FATAL_FAILURE(Start(/*grace_seconds=*/5));
  ASSERT_TRUE(server_->Signal(SIGHUP).ok());
  // The reload is logged; the server keeps serving.
  const absl::Time deadline = absl::Now() + absl::Seconds(10);
  while (Log().find("SIGHUP, models reloaded") == std::string::npos &&
         absl::Now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_NE(Log().find("SIGHUP, models reloaded: OK"), std::string::npos)
      << Log();
  absl::StatusOr<bool> serving = client_->IsServing("");
  ASSERT_TRUE(serving.ok()) << serving.status() << Log();
  EXPECT_TRUE(*serving);
  absl::StatusOr<int> code = server_->Terminate(absl::Seconds(20));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 0) << Log();
}

// /metrics answers scrape after scrape, and the server lives on. With
// prometheus-cpp-pull's civetweb workers (100 KiB stacks, less the TLS of
// every library loaded) the OpenBLAS-like state crashed the first scrape.
TEST_P(ShutdownDrainTest, MetricsScrapesAreServed) {
  ServerProcess::Options options = Options(/*grace_seconds=*/5);
  options.flags.push_back("--metrics_listen=127.0.0.1:0");  // last one wins
  absl::StatusOr<std::unique_ptr<ServerProcess>> started =
      ServerProcess::Start(options);
  ASSERT_TRUE(started.ok()) << started.status() << Log();
  server_ = *std::move(started);
  // The start line names the port: "... (metrics port P), replica R, state
  // in ...".
  const std::string log = Log();
  const size_t at = log.find("(metrics port ");
  ASSERT_NE(at, std::string::npos) << log;
  const int port = std::atoi(log.c_str() + at + std::strlen("(metrics port "));
  ASSERT_GT(port, 0) << log;
  // The series of ServerProcess::Start's health Checks is recorded when
  // the call is done on the server, which may come just after the client
  // has its reply: wait for it once, then every scrape must carry it.
  const absl::Time recorded_by = absl::Now() + absl::Seconds(10);
  while (
      server::HttpGet(port, "/metrics").find("transeg_rpc_duration_seconds") ==
          std::string::npos &&
      absl::Now() < recorded_by) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (int scrape = 0; scrape < 20; ++scrape) {
    const std::string page = server::HttpGet(port, "/metrics");
    ASSERT_NE(page.find("HTTP/1.1 200 OK"), std::string::npos)
        << "scrape " << scrape << ": " << page << Log();
    EXPECT_NE(page.find("transeg_rpc_duration_seconds"), std::string::npos);
  }
  // ServerProcess::Start asked health Check until SERVING: the binary
  // labels gRPC's own health service by name, not "unknown".
  EXPECT_NE(server::HttpGet(port, "/metrics")
                .find("method=\"Check\",service=\"grpc.health.v1.Health\""),
            std::string::npos);
  absl::StatusOr<int> code = server_->Terminate(absl::Seconds(20));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 0) << Log();
}

INSTANTIATE_TEST_SUITE_P(MachineStates, ShutdownDrainTest,
                         ::testing::Values(MachineState::kOpenBlasLike,
                                           MachineState::kSystemBlas,
                                           MachineState::kReferenceBlas),
                         Name);

}  // namespace
}  // namespace transeg::crash
