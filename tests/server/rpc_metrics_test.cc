// Integration test of the RPC metrics (server/ops/telemetry.h) as a client that
// does not use transeg's own stubs sees them: calls to methods no service
// registered, calls broken off by deadline, cancel or gRPC's own size limit,
// and a cancelled health Watch, then the /metrics page as Prometheus reads
// it. Found by an independent Python client: unknown paths left
// transeg_active_streams at +1 per call plus a series of random bytes (a
// dangling read of the call's method string), every invented path added a
// series, and broken-off uploads were recorded as OK.
#include <chrono>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/test_images.h"

namespace transeg::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

constexpr int64_t kMaxFrameBytes = 1 << 20;

// True when `text` is well-formed UTF-8 (what the Prometheus text format
// requires of label values).
bool IsUtf8(absl::string_view text) {
  for (size_t i = 0; i < text.size();) {
    const auto lead = static_cast<uint8_t>(text[i]);
    int extra = 0;
    if (lead >= 0x80) {
      if ((lead >> 5) == 0x06) {
        extra = 1;
      } else if ((lead >> 4) == 0x0E) {
        extra = 2;
      } else if ((lead >> 3) == 0x1E) {
        extra = 3;
      } else {
        return false;
      }
    }
    if (i + extra >= text.size()) return extra == 0;
    for (int k = 1; k <= extra; ++k) {
      if ((static_cast<uint8_t>(text[i + k]) >> 6) != 0x02) return false;
    }
    i += 1 + extra;
  }
  return true;
}

// The value of the sample line `series` (name and labels exactly as the
// /metrics page writes them), or -1 when the page has no such line.
double Sample(const std::string& page, const std::string& series) {
  for (absl::string_view line : absl::StrSplit(page, '\n')) {
    if (absl::StartsWith(line, series) && line.size() > series.size() &&
        line[series.size()] == ' ') {
      return std::stod(std::string(line.substr(series.size() + 1)));
    }
  }
  return -1;
}

std::string UploadSeries(const char* code) {
  return absl::StrCat(
      "transeg_rpc_duration_seconds_count{code=\"", code,
      "\",method=\"UploadSequence\",service=\"transeg.v1.LabellingService\"}");
}

class RpcMetricsTest : public ServerFixture {
 protected:
  void SetUp() override {
    ServerOptions options;
    options.max_frame_bytes = kMaxFrameBytes;
    ASSERT_NO_FATAL_FAILURE(StartServer(options, /*with_metrics=*/true));
    channel_ = grpc::CreateChannel(server_->target(),
                                   grpc::InsecureChannelCredentials());
  }

  std::string Scrape() { return HttpGet(server_->metrics_port(), "/metrics"); }

  // Scrapes until `series` reads `value` (a call's metrics are written when
  // the server has torn it down, a moment after the client saw its end);
  // returns the last page.
  std::string AwaitSample(const std::string& series, double value) {
    std::string page;
    for (int attempt = 0; attempt < 100; ++attempt) {
      page = Scrape();
      if (Sample(page, series) == value) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    EXPECT_EQ(Sample(page, series), value) << series << "\n" << page;
    return page;
  }

  // Scrapes until every transeg_active_streams series is 0.
  std::string AwaitNoActiveStreams() {
    std::string page;
    std::vector<std::string> active;
    for (int attempt = 0; attempt < 100; ++attempt) {
      page = Scrape();
      active.clear();
      for (absl::string_view line : absl::StrSplit(page, '\n')) {
        if (absl::StartsWith(line, "transeg_active_streams{") &&
            !absl::EndsWith(line, " 0")) {
          active.emplace_back(line);
        }
      }
      if (active.empty()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    EXPECT_THAT(active, ::testing::IsEmpty()) << page;
    return page;
  }

  grpc::Status CallGeneric(const std::string& path) {
    grpc::GenericStub stub(channel_);
    grpc::ClientContext context;
    grpc::Slice empty("");
    grpc::ByteBuffer request(&empty, 1);
    grpc::ByteBuffer response;
    std::promise<grpc::Status> done;
    stub.UnaryCall(&context, path, grpc::StubOptions(), &request, &response,
                   [&done](grpc::Status status) { done.set_value(status); });
    return done.get_future().get();
  }

  std::shared_ptr<grpc::Channel> channel_;
};

TEST_F(RpcMetricsTest, UnknownMethodsShareOneSeriesAndLeaveNoStreamCounted) {
  std::vector<std::string> paths = {
      "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
      "/transeg.v1.LabellingService/NoSuchMethod",
  };
  for (int i = 0; i < 20; ++i) {
    paths.push_back(absl::StrCat("/made.up.Service", i, "/Method", i));
  }
  for (const std::string& path : paths) {
    EXPECT_EQ(CallGeneric(path).error_code(), grpc::StatusCode::UNIMPLEMENTED)
        << path;
  }
  std::string page = AwaitSample(
      "transeg_rpc_duration_seconds_count{code=\"UNIMPLEMENTED\",method="
      "\"unknown\",service=\"unknown\"}",
      static_cast<double>(paths.size()));
  page = AwaitNoActiveStreams();
  EXPECT_TRUE(IsUtf8(page));
  EXPECT_THAT(page, Not(HasSubstr("method=\"\"")));
  EXPECT_THAT(page, Not(HasSubstr("made.up")));
  EXPECT_THAT(page, Not(HasSubstr("NoSuchMethod")));
  EXPECT_THAT(page, Not(HasSubstr("grpc.reflection.v1.")));
  // The served methods keep their names: health is one.
  grpc::health::v1::HealthCheckResponse health;
  grpc::ClientContext context;
  ASSERT_TRUE(grpc::health::v1::Health::NewStub(channel_)
                  ->Check(&context, {}, &health)
                  .ok());
  AwaitSample(
      "transeg_rpc_duration_seconds_count{code=\"OK\",method=\"Check\","
      "service=\"grpc.health.v1.Health\"}",
      1);
}

TEST_F(RpcMetricsTest, BrokenOffCallsAreRecordedWithTheCodeTheyEndedWith) {
  const std::string frame = testing::NoiseJpeg(64, 48, 1);
  {  // The deadline passes mid-stream (2 s: long enough for a loaded
     // machine to start the call's handler first).
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(2));
    v1::UploadSummary summary;
    auto writer = labelling_->UploadSequence(&context, &summary);
    ASSERT_TRUE(writer->Write(MakeFrame("broken", 0, frame)));
    std::this_thread::sleep_for(std::chrono::milliseconds(2400));
    EXPECT_EQ(writer->Finish().error_code(),
              grpc::StatusCode::DEADLINE_EXCEEDED);
    AwaitSample(UploadSeries("DEADLINE_EXCEEDED"), 1);
  }
  {  // The client cancels mid-stream.
    grpc::ClientContext context;
    v1::UploadSummary summary;
    auto writer = labelling_->UploadSequence(&context, &summary);
    ASSERT_TRUE(writer->Write(MakeFrame("broken", 1, frame)));
    context.TryCancel();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
    AwaitSample(UploadSeries("CANCELLED"), 1);
  }
  {  // gRPC refuses a message above its receive limit before any handler
     // sees it; gRPC C++ gives the server no code for that, only that the
     // call was cancelled (docs/metrics.md).
    grpc::ClientContext context;
    v1::UploadSummary summary;
    auto writer = labelling_->UploadSequence(&context, &summary);
    writer->Write(MakeFrame("broken", 2, std::string(2 * kMaxFrameBytes, 'x')));
    EXPECT_EQ(writer->Finish().error_code(),
              grpc::StatusCode::RESOURCE_EXHAUSTED);
    AwaitSample(UploadSeries("CANCELLED"), 2);
  }
  {  // A health Watch the client stops.
    grpc::ClientContext context;
    grpc::health::v1::HealthCheckRequest request;
    auto reader =
        grpc::health::v1::Health::NewStub(channel_)->Watch(&context, request);
    grpc::health::v1::HealthCheckResponse response;
    ASSERT_TRUE(reader->Read(&response));
    context.TryCancel();
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
    const std::string page = AwaitSample(
        "transeg_rpc_duration_seconds_count{code=\"CANCELLED\",method="
        "\"Watch\",service=\"grpc.health.v1.Health\"}",
        1);
    EXPECT_THAT(page, Not(HasSubstr("code=\"UNKNOWN\"")));
  }
  // No broken-off upload counts as a success.
  const std::string page = AwaitNoActiveStreams();
  EXPECT_EQ(Sample(page, UploadSeries("OK")), -1) << page;
}

TEST_F(RpcMetricsTest, AuthRejectionsAreExportedAtZeroWithoutTokens) {
  const std::string page = Scrape();
  EXPECT_EQ(
      Sample(page, "transeg_auth_rejections_total{code=\"UNAUTHENTICATED\"}"),
      0)
      << page;
  EXPECT_EQ(
      Sample(page, "transeg_auth_rejections_total{code=\"PERMISSION_DENIED\"}"),
      0)
      << page;
}

}  // namespace
}  // namespace transeg::server
