// The caps on calls running at once (server/ops/call_limit.h): CallLimit on its
// own, then the real server with one batch call and one live stream at most.
// A call beyond a cap is RESOURCE_EXHAUSTED with a message naming the cap and
// its flag, the running call is not disturbed, and once the client has seen
// it end the next call is served at once.
#include "server/ops/call_limit.h"

#include "core/io/file.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/server/server_fixture.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

TEST(CallLimitTest, RefusesBeyondTheCapAndTakesCallsAgainWhenSlotsReturn) {
  CallLimit limit("batch calls", "--max_batch_calls", 2);
  absl::StatusOr<CallLimit::Slot> first = limit.Acquire();
  absl::StatusOr<CallLimit::Slot> second = limit.Acquire();
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_EQ(limit.in_use(), 2);
  absl::StatusOr<CallLimit::Slot> third = limit.Acquire();
  EXPECT_EQ(third.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(),
              HasSubstr("running 2 batch calls, as many as it takes at once "
                        "(--max_batch_calls 2)"));
  {
    CallLimit::Slot moved = *std::move(first);  // Still one place.
    EXPECT_EQ(limit.in_use(), 2);
  }
  EXPECT_EQ(limit.in_use(), 1);
  absl::StatusOr<CallLimit::Slot> again = limit.Acquire();
  EXPECT_TRUE(again.ok());
  *second = *std::move(again);  // The place second held is given back.
  EXPECT_EQ(limit.in_use(), 1);
  second->Reset();
  EXPECT_EQ(limit.in_use(), 0);
  second->Reset();  // Empty now: nothing more to give back.
  EXPECT_EQ(limit.in_use(), 0);
}

TEST(CallLimitTest, ZeroIsNoCap) {
  CallLimit limit("streams", "--max_live_streams", 0);
  std::vector<CallLimit::Slot> slots;
  for (int i = 0; i < 100; ++i) {
    absl::StatusOr<CallLimit::Slot> slot = limit.Acquire();
    ASSERT_TRUE(slot.ok()) << i;
    slots.push_back(*std::move(slot));
  }
  EXPECT_EQ(limit.in_use(), 100);
}

constexpr char kSequence[] = "blackswan";
constexpr int kFrames = 30;

class ServerCallLimitTest : public ServerFixture {
 protected:
  void StartCapped(const fs::path& data) {
    ServerOptions options;
    options.max_batch_calls = 1;
    options.max_live_streams = 1;
    ASSERT_NO_FATAL_FAILURE(StartServer(options));
    ASSERT_NO_FATAL_FAILURE(UploadBlackswan(data, kSequence, kFrames));
    ASSERT_NO_FATAL_FAILURE(SubmitBlackswanMasks(data, kSequence, {0}));
  }

  // One SelectFrames call of a 2-frame budget: its status.
  grpc::Status Select() {
    v1::SelectRequest request;
    request.add_sequence_ids(kSequence);
    request.set_budget_per_sequence(2);
    grpc::ClientContext context;
    auto reader = labelling_->SelectFrames(&context, request);
    v1::Pick pick;
    while (reader->Read(&pick)) {
    }
    return reader->Finish();
  }
};

TEST_F(ServerCallLimitTest, BatchCallsBeyondTheCapAreRefusedUntilOneEnds) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  ASSERT_NO_FATAL_FAILURE(StartCapped(data));

  // A propagation in progress: its first result is read, the other 29 are
  // still to be computed.
  v1::PropagateRequest request;
  request.set_sequence_id(kSequence);
  grpc::ClientContext running;
  auto propagation = segmentation_->Propagate(&running, request);
  v1::FrameSegmentation first;
  ASSERT_TRUE(propagation->Read(&first));

  const grpc::Status select = Select();
  EXPECT_EQ(select.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(select.error_message(),
              HasSubstr("running 1 batch calls (SelectFrames, Propagate), as "
                        "many as it takes at once (--max_batch_calls 1)"));
  grpc::ClientContext second_context;
  auto second = segmentation_->Propagate(&second_context, request);
  v1::FrameSegmentation ignored;
  EXPECT_FALSE(second->Read(&ignored));
  EXPECT_EQ(second->Finish().error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);

  // The running call was not disturbed: every frame arrives.
  int results = 1;
  while (propagation->Read(&ignored)) ++results;
  const grpc::Status finished = propagation->Finish();
  EXPECT_TRUE(finished.ok()) << finished.error_message();
  EXPECT_EQ(results, kFrames);

  // The place was given back before the call ended: served at once.
  const grpc::Status after = Select();
  EXPECT_TRUE(after.ok()) << after.error_message();
}

TEST_F(ServerCallLimitTest, LiveStreamsBeyondTheCapAreRefusedUntilOneEnds) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  ASSERT_NO_FATAL_FAILURE(StartCapped(data));
  v1::LiveFrame frame;
  frame.set_reference_sequence_id(kSequence);
  frame.mutable_frame()->set_sequence_id("robot");
  frame.mutable_frame()->set_index(1);
  frame.mutable_frame()->set_image(
      *io::ReadFileBytes(BlackswanFramePath(data, 1)));

  // One stream open: a frame sent and answered, the stream kept open.
  grpc::ClientContext open_context;
  auto open = segmentation_->SegmentLive(&open_context);
  ASSERT_TRUE(open->Write(frame));
  v1::FrameSegmentation reply;
  ASSERT_TRUE(open->Read(&reply));

  auto stream_once = [&] {
    grpc::ClientContext context;
    auto stream = segmentation_->SegmentLive(&context);
    stream->Write(frame);  // May fail: the server may have ended the call.
    stream->WritesDone();
    v1::FrameSegmentation ignored;
    while (stream->Read(&ignored)) {
    }
    return stream->Finish();
  };
  const grpc::Status refused = stream_once();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(),
              HasSubstr("running 1 SegmentLive streams, as many as it takes "
                        "at once (--max_live_streams 1)"));

  // The open stream still serves, then ends normally.
  frame.mutable_frame()->set_index(2);
  ASSERT_TRUE(open->Write(frame));
  ASSERT_TRUE(open->Read(&reply));
  EXPECT_EQ(reply.index(), 2);
  open->WritesDone();
  EXPECT_FALSE(open->Read(&reply));
  const grpc::Status closed = open->Finish();
  EXPECT_TRUE(closed.ok()) << closed.error_message();

  const grpc::Status after = stream_once();
  EXPECT_TRUE(after.ok()) << after.error_message();
}

TEST(ServerOptionsTest, NegativeCapsAreRefused) {
  testing::ScopedTempDir dir;
  ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = "";
  options.data_dir = dir.path();
  options.max_live_streams = -1;
  absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
  EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(server.status().message(), HasSubstr("max_live_streams is -1"));
}

}  // namespace
}  // namespace transeg::server
