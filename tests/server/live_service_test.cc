// Integration test of SegmentLive: the real server on 127.0.0.1:0 with the
// real DAVIS blackswan frames uploaded and the annotation masks of frames 0
// and 25 submitted as the reference set. A robot streams frames under a
// second sequence id; the results come back in order and equal core's
// LabelPropagator run directly on the same reference set, bit for bit.
// Back-pressure, bad inputs (each with its code, after which the server
// still serves) and cancellation are covered too.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "core/data/ontology.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/propagation/label_propagator.h"
#include "core/store/sqlite_store.h"
#include "core/vit/preprocess.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/imgproc.hpp"
#include "prometheus/metric_family.h"
#include "server/models/model_directory.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/segment_live_reactor.h"
#include "server/rpc/segmentation_service.h"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr char kReference[] = "blackswan";
constexpr char kRobot[] = "robot-1";
// Frames uploaded to the reference sequence, and those annotated.
constexpr int kStoredFrames = 26;
const std::vector<int64_t> kAnnotated = {0, 25};

std::string FramePath(const fs::path& data, int t) {
  return BlackswanFramePath(data, t).string();
}

std::string MaskPath(const fs::path& data, int t) {
  return BlackswanMaskPath(data, t).string();
}

std::string ReadBytes(const std::string& path) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(path);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : std::string();
}

v1::LiveFrame Live(const std::string& image, int64_t index,
                   const std::string& reference = "",
                   const std::string& model = "") {
  v1::LiveFrame message;
  message.mutable_frame()->set_sequence_id(kRobot);
  message.mutable_frame()->set_index(index);
  message.mutable_frame()->set_image(image);
  message.set_reference_sequence_id(reference);
  message.set_model(model);
  return message;
}

// What one SegmentLive call returned.
struct LiveResult {
  std::vector<v1::FrameSegmentation> replies;
  grpc::Status status;
};

class LiveServiceTest : public ServerFixture {
 protected:
  void SetUp() override { StartServer(); }

  // (Re)starts the server over the same store with `model_dir`.
  void StartServerWithModels(const fs::path& model_dir) {
    ServerOptions options;
    options.model_dir = model_dir;
    StartServer(options);
  }

  // Uploads frames 0..count-1 of blackswan as `sequence` and submits the
  // masks of `annotated` as annotations.
  void Store(const fs::path& data, const std::string& sequence, int count,
             const std::vector<int64_t>& annotated) {
    ASSERT_NO_FATAL_FAILURE(UploadBlackswan(data, sequence, count));
    if (!annotated.empty()) SubmitBlackswanMasks(data, sequence, annotated);
  }

  // Sends `messages` from a second thread while reading every reply, as a
  // robot would; `read_delay` slows the reader down.
  LiveResult Stream(const std::vector<v1::LiveFrame>& messages,
                    std::chrono::milliseconds read_delay = {}) {
    grpc::ClientContext context;
    auto stream = segmentation_->SegmentLive(&context);
    std::thread writer([&] {
      for (const v1::LiveFrame& message : messages) {
        if (!stream->Write(message)) break;  // The server ended the call.
      }
      stream->WritesDone();
    });
    LiveResult result;
    v1::FrameSegmentation reply;
    for (;;) {
      std::this_thread::sleep_for(read_delay);
      if (!stream->Read(&reply)) break;
      result.replies.push_back(reply);
    }
    writer.join();
    result.status = stream->Finish();
    return result;
  }

  // The server still answers: a one-frame stream on the stored reference.
  void ExpectServing(const fs::path& data) {
    LiveResult ok =
        Stream({Live(ReadBytes(FramePath(data, 3)), 3, kReference)});
    EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
    EXPECT_EQ(ok.replies.size(), 1u);
  }
};

// Features as the server computes them: the DAVIS resize, then the
// extractor (design.md §1.3).
features::FeatureMap DavisFeatures(const features::FeatureExtractor& extractor,
                                   const cv::Mat& bgr) {
  cv::Mat resized;
  cv::resize(bgr, resized, vit::DavisResizeTarget(bgr.rows, bgr.cols, 480), 0,
             0, cv::INTER_LINEAR);
  absl::StatusOr<features::FeatureMap> map = extractor.Extract(resized);
  EXPECT_TRUE(map.ok()) << map.status();
  return map.ok() ? *std::move(map) : features::FeatureMap();
}

TEST_F(LiveServiceTest, StreamsInOrderAndEqualsCorePropagation) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Store(data, kReference, kStoredFrames, kAnnotated);
  constexpr int kLive = 20;
  std::vector<v1::LiveFrame> messages;
  for (int t = 1; t <= kLive; ++t) {
    messages.push_back(Live(ReadBytes(FramePath(data, t)), t,
                            t == 1 ? kReference : "", t == 1 ? "builtin" : ""));
  }
  const LiveResult result = Stream(messages);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_EQ(result.replies.size(), static_cast<size_t>(kLive));

  // The same reference set through core directly.
  absl::StatusOr<std::unique_ptr<features::BuiltinFeatureExtractor>> extractor =
      features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  const data::Ontology* davis = data::Ontology::FindBuiltin("davis");
  ASSERT_NE(davis, nullptr);
  std::vector<bool> is_void(256, false);
  for (int id = 0; id < 256; ++id) is_void[id] = davis->IsIgnored(id);
  std::vector<features::FeatureMap> ref_features;
  std::vector<cv::Mat> ref_labels;
  std::vector<int> class_ids;
  for (int64_t t : kAnnotated) {
    absl::StatusOr<cv::Mat> labels =
        data::ReadLabelMap(MaskPath(data, t), *davis);
    ASSERT_TRUE(labels.ok()) << labels.status();
    absl::StatusOr<cv::Mat> bgr = io::ReadImageFile(FramePath(data, t));
    ASSERT_TRUE(bgr.ok());
    ref_features.push_back(DavisFeatures(**extractor, *bgr));
    ref_labels.push_back(*labels);
    const cv::Mat grid = propagation::ResizeLabelsNearest(
        *labels,
        cv::Size(ref_features.back().grid_w, ref_features.back().grid_h));
    for (int id : propagation::PresentClassIds(grid, is_void)) {
      class_ids.push_back(id);
    }
  }
  std::sort(class_ids.begin(), class_ids.end());
  class_ids.erase(std::unique(class_ids.begin(), class_ids.end()),
                  class_ids.end());
  ASSERT_EQ(class_ids, (std::vector<int>{0, 1}));
  absl::StatusOr<std::unique_ptr<propagation::LabelPropagator>> propagator =
      propagation::LabelPropagator::Create({}, class_ids);
  ASSERT_TRUE(propagator.ok());
  ASSERT_TRUE((*propagator)->SetReferences(ref_features, ref_labels).ok());

  double iou_sum = 0;
  for (int i = 0; i < kLive; ++i) {
    const v1::FrameSegmentation& reply = result.replies[i];
    const int t = i + 1;
    SCOPED_TRACE(absl::StrFormat("frame %d", t));
    EXPECT_EQ(reply.sequence_id(), kRobot);
    EXPECT_EQ(reply.index(), t);
    EXPECT_EQ(reply.model(), "builtin");
    EXPECT_EQ(reply.ontology(), "davis");
    EXPECT_EQ(reply.frames_done(), i + 1);
    EXPECT_EQ(reply.frames_total(), 0);
    EXPECT_GE(reply.frames_queued(), 1);
    EXPECT_GT(reply.seconds(), 0.0);
    ASSERT_EQ(reply.labels().width(), 854);
    ASSERT_EQ(reply.labels().height(), 480);
    const std::string& png = reply.labels().png();
    const cv::Mat got =
        cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8UC1,
                             const_cast<char*>(png.data())),
                     cv::IMREAD_UNCHANGED);
    ASSERT_EQ(got.type(), CV_8UC1);

    absl::StatusOr<cv::Mat> bgr = io::ReadImageFile(FramePath(data, t));
    ASSERT_TRUE(bgr.ok());
    absl::StatusOr<propagation::PropagatedFrame> want =
        (*propagator)->Push(DavisFeatures(**extractor, *bgr), bgr->size());
    ASSERT_TRUE(want.ok()) << want.status();
    EXPECT_EQ(cv::countNonZero(got != want->labels), 0);
    EXPECT_EQ(reply.confidence(), static_cast<double>(want->confidence));

    // Not a vacuous equality: the swan is found.
    absl::StatusOr<cv::Mat> truth =
        data::ReadLabelMap(MaskPath(data, t), *davis);
    ASSERT_TRUE(truth.ok());
    const double inter = cv::countNonZero((got == 1) & (*truth == 1));
    const double uni = cv::countNonZero((got == 1) | (*truth == 1));
    iou_sum += inter / uni;
  }
  const double mean_iou = iou_sum / kLive;
  EXPECT_GT(mean_iou, 0.5);
  std::printf(
      "live blackswan frames 1-%d from references {0, 25}: object "
      "IoU mean %.4f\n",
      kLive, mean_iou);
}

TEST_F(LiveServiceTest, ViTOfTheModelDirectoryEqualsCore) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const fs::path models = dir_.path() / "models";
  fs::create_directories(models);
  const fs::path mini = "tests/testdata/vit/mini_dino.safetensors";
  fs::copy_file(mini, models / "mini.safetensors");
  StartServerWithModels(models);
  Store(data, kReference, 1, {0});
  constexpr int kLive = 2;
  std::vector<v1::LiveFrame> messages;
  for (int t = 1; t <= kLive; ++t) {
    messages.push_back(Live(ReadBytes(FramePath(data, t)), t,
                            t == 1 ? kReference : "", t == 1 ? "mini" : ""));
  }
  const LiveResult result = Stream(messages);
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_EQ(result.replies.size(), static_cast<size_t>(kLive));

  // Core directly: DINO's video-segmentation normalisation (the default).
  absl::StatusOr<std::unique_ptr<features::VitFeatureExtractor>> vit =
      features::VitFeatureExtractor::Load(mini);
  ASSERT_TRUE(vit.ok()) << vit.status();
  const data::Ontology* davis = data::Ontology::FindBuiltin("davis");
  absl::StatusOr<cv::Mat> labels =
      data::ReadLabelMap(MaskPath(data, 0), *davis);
  ASSERT_TRUE(labels.ok());
  absl::StatusOr<cv::Mat> bgr0 = io::ReadImageFile(FramePath(data, 0));
  ASSERT_TRUE(bgr0.ok());
  const features::FeatureMap ref = DavisFeatures(**vit, *bgr0);
  std::vector<bool> is_void(256, false);
  for (int id = 0; id < 256; ++id) is_void[id] = davis->IsIgnored(id);
  absl::StatusOr<std::unique_ptr<propagation::LabelPropagator>> propagator =
      propagation::LabelPropagator::Create(
          {}, propagation::PresentClassIds(
                  propagation::ResizeLabelsNearest(
                      *labels, cv::Size(ref.grid_w, ref.grid_h)),
                  is_void));
  ASSERT_TRUE(propagator.ok());
  ASSERT_TRUE((*propagator)->SetReferences({ref}, {*labels}).ok());
  for (int i = 0; i < kLive; ++i) {
    const v1::FrameSegmentation& reply = result.replies[i];
    EXPECT_EQ(reply.model(), "mini");
    absl::StatusOr<cv::Mat> bgr = io::ReadImageFile(FramePath(data, i + 1));
    ASSERT_TRUE(bgr.ok());
    absl::StatusOr<propagation::PropagatedFrame> want =
        (*propagator)->Push(DavisFeatures(**vit, *bgr), bgr->size());
    ASSERT_TRUE(want.ok()) << want.status();
    const std::string& png = reply.labels().png();
    const cv::Mat got =
        cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8UC1,
                             const_cast<char*>(png.data())),
                     cv::IMREAD_UNCHANGED);
    ASSERT_EQ(got.size(), want->labels.size());
    EXPECT_EQ(cv::countNonZero(got != want->labels), 0);
    EXPECT_EQ(reply.confidence(), static_cast<double>(want->confidence));
  }
}

TEST_F(LiveServiceTest, BoundedQueueSlowsAFastRobotAndDropsNothing) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Store(data, kReference, kStoredFrames, kAnnotated);
  // The robot sends as fast as the transport takes its frames and reads
  // slowly: the server segments (~tens of ms a frame) slower than the frames
  // arrive, and sends faster than they are read.
  constexpr int kLive = 16;
  std::vector<v1::LiveFrame> messages;
  for (int t = 0; t < kLive; ++t) {
    messages.push_back(
        Live(ReadBytes(FramePath(data, t)), t, t == 0 ? kReference : ""));
  }
  const LiveResult result = Stream(messages, std::chrono::milliseconds(40));
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_EQ(result.replies.size(), static_cast<size_t>(kLive));
  int most_queued = 0;
  for (int i = 0; i < kLive; ++i) {
    EXPECT_EQ(result.replies[i].index(), i);
    EXPECT_LE(result.replies[i].frames_queued(),
              SegmentLiveOptions().queue_frames);
    most_queued = std::max(most_queued, result.replies[i].frames_queued());
  }
  // The bound was reached, so the reads really stopped at it.
  EXPECT_EQ(most_queued, SegmentLiveOptions().queue_frames);
}

TEST(LiveServerOptionsTest, QueueBoundBelowOneIsRefused) {
  testing::ScopedTempDir dir;
  ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = "";
  options.data_dir = dir.path() / "store";
  options.live_queue_frames = 0;
  absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
  EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(server.status().message()),
              HasSubstr("live_queue_frames"));
}

TEST_F(LiveServiceTest, BadInputsGetTheirCodesAndTheServerKeepsServing) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Store(data, kReference, kStoredFrames, kAnnotated);
  Store(data, "bare", 2, {});
  const std::string f0 = ReadBytes(FramePath(data, 0));
  const std::string f1 = ReadBytes(FramePath(data, 1));
  cv::Mat small;
  cv::resize(cv::imread(FramePath(data, 1)), small, cv::Size(427, 240));
  std::vector<uchar> small_jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", small, small_jpeg));
  const std::string small_bytes(small_jpeg.begin(), small_jpeg.end());

  struct Case {
    const char* what;
    std::vector<v1::LiveFrame> messages;
    grpc::StatusCode code;
    // Results expected before the error (the frames before the bad one).
    size_t replies;
    std::vector<std::string> message_has;
  };
  v1::LiveFrame other_sequence = Live(f1, 1);
  other_sequence.mutable_frame()->set_sequence_id("robot-2");
  v1::LiveFrame no_frame;
  no_frame.set_reference_sequence_id(kReference);
  const std::vector<Case> cases = {
      {"unknown reference",
       {Live(f0, 0, "nosuch")},
       grpc::StatusCode::NOT_FOUND,
       0,
       {"robot-1/0", "nosuch"}},
      {"reference without masks",
       {Live(f0, 0, "bare")},
       grpc::StatusCode::FAILED_PRECONDITION,
       0,
       {"robot-1/0", "\"bare\"", "no annotation masks"}},
      {"unknown model",
       {Live(f0, 0, kReference, "dino_nosuch")},
       grpc::StatusCode::NOT_FOUND,
       0,
       {"dino_nosuch", "available: builtin"}},
      {"no reference in the first message",
       {Live(f0, 0)},
       grpc::StatusCode::INVALID_ARGUMENT,
       0,
       {"robot-1/0", "reference_sequence_id"}},
      {"no frame",
       {no_frame},
       grpc::StatusCode::INVALID_ARGUMENT,
       0,
       {"carries no frame"}},
      {"undecodable frame",
       {Live(f0, 0, kReference), Live("not an image", 1)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1"}},
      {"truncated frame",
       {Live(f0, 0, kReference), Live(testing::CutJpeg(f1, f1.size() / 2), 1)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "jpeg image does not decode: Premature end of JPEG file"}},
      {"headers only",
       {Live(f0, 0, kReference), Live(testing::JpegHeadersOnly(f1), 1)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "Premature end of JPEG file"}},
      {"above the pixel limit",
       {Live(f0, 0, kReference),
        Live(testing::JpegDeclaring(f1, 11000, 11000), 1)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "11000x11000", "more than the limit of 33554432"}},
      {"size change",
       {Live(f0, 0, kReference), Live(small_bytes, 1)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "427x240", "854x480"}},
      {"index not increasing",
       {Live(f0, 5, kReference), Live(f1, 5)},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/5", "index 5 follows index 5"}},
      {"negative index",
       {Live(f0, -1, kReference)},
       grpc::StatusCode::INVALID_ARGUMENT,
       0,
       {"robot-1/-1", ">= 0"}},
      {"another reference later",
       {Live(f0, 0, kReference), Live(f1, 1, "bare")},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "\"bare\" differs"}},
      {"another model later",
       {Live(f0, 0, kReference), Live(f1, 1, "", "vit_small")},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-1/1", "\"vit_small\" differs from the stream's \"builtin\""}},
      {"another sequence later",
       {Live(f0, 0, kReference), other_sequence},
       grpc::StatusCode::INVALID_ARGUMENT,
       1,
       {"robot-2/1", "robot-1"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    const LiveResult result = Stream(c.messages);
    EXPECT_EQ(result.status.error_code(), c.code)
        << result.status.error_message();
    EXPECT_EQ(result.replies.size(), c.replies);
    for (const std::string& part : c.message_has) {
      EXPECT_THAT(result.status.error_message(), HasSubstr(part));
    }
    ExpectServing(data);
  }
}

TEST_F(LiveServiceTest, CancelMidStreamEndsTheCall) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  Store(data, kReference, kStoredFrames, kAnnotated);
  const std::string f0 = ReadBytes(FramePath(data, 0));
  grpc::ClientContext context;
  auto stream = segmentation_->SegmentLive(&context);
  ASSERT_TRUE(stream->Write(Live(f0, 0, kReference)));
  for (int t = 1; t < 6; ++t) ASSERT_TRUE(stream->Write(Live(f0, t)));
  v1::FrameSegmentation reply;
  ASSERT_TRUE(stream->Read(&reply));
  EXPECT_EQ(reply.index(), 0);
  context.TryCancel();
  while (stream->Read(&reply)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  ExpectServing(data);
}

// The service on its own gRPC server with its own store, metrics and a
// queue bound of 2, so that transeg_queue_depth{queue="live"} can be read
// while a call runs.
class LiveQueueTest : public ::testing::Test {
 protected:
  static constexpr int kBound = 2;

  void SetUp() override {
    absl::StatusOr<std::unique_ptr<store::Store>> store =
        store::OpenSqliteStore({.data_dir = dir_.path() / "store"});
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
    // No model directory: the builtin extractor only, loaded at once.
    models_ = std::make_unique<ModelCatalog>(fs::path());
    SegmentLiveOptions live;
    live.queue_frames = kBound;
    service_ = std::make_unique<SegmentationService>(
        store_.get(), models_.get(),
        JobService{.board = board_.get(), .runner = &runner_}, &metrics_,
        &no_cap_, &no_cap_, int64_t{64} << 20, live);
    StandaloneServer alone = ServeAlone(service_.get());
    ASSERT_NE(alone.server, nullptr);
    server_ = std::move(alone.server);
    stub_ = v1::SegmentationService::NewStub(alone.channel);
  }

  void TearDown() override {
    if (server_ != nullptr) server_->Shutdown();
  }

  // Stores blackswan frames 0..2 and the mask of frame 0 directly.
  void StoreReference(const fs::path& data) {
    for (int t = 0; t < 3; ++t) {
      store::FrameUpload frame;
      frame.sequence_id = kReference;
      frame.index = t;
      frame.encoded = ReadBytes(FramePath(data, t));
      ASSERT_TRUE(store_->PutFrame(frame).ok());
    }
    store::MaskUpload mask;
    mask.sequence_id = kReference;
    mask.index = 0;
    mask.png = ReadBytes(MaskPath(data, 0));
    mask.ontology = "davis";
    ASSERT_TRUE(store_->PutMask(mask).ok());
  }

  // transeg_queue_depth{queue="live"}, 0 before the first frame.
  double LiveQueueDepth() {
    for (const prometheus::MetricFamily& family :
         metrics_.registry()->Collect()) {
      if (family.name != "transeg_queue_depth") continue;
      for (const prometheus::ClientMetric& metric : family.metric) {
        for (const prometheus::ClientMetric::Label& label : metric.label) {
          if (label.name == "queue" && label.value == "live") {
            return metric.gauge.value;
          }
        }
      }
    }
    return 0;
  }

  testing::ScopedTempDir dir_;
  ServerMetrics metrics_;
  CallLimit no_cap_{"calls", "no flag", 0};  // Batch calls and streams.
  // SegmentLive runs no job: the runner only names the replica.
  std::unique_ptr<store::JobBoard> board_ = store::NewMemoryJobBoard();
  JobRunner runner_{board_.get(), {.replica_id = "standalone"}, {}};
  std::unique_ptr<store::Store> store_;
  std::unique_ptr<ModelCatalog> models_;
  std::unique_ptr<SegmentationService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::SegmentationService::Stub> stub_;
};

TEST_F(LiveQueueTest, GaugeStaysWithinTheBoundAndReturnsToZero) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StoreReference(data);
  const std::string f1 = ReadBytes(FramePath(data, 1));
  constexpr int kLive = 12;
  std::atomic<bool> done{false};
  std::atomic<double> most{0};
  std::thread watcher([&] {
    while (!done) {
      most = std::max(most.load(), LiveQueueDepth());
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  grpc::ClientContext context;
  auto stream = stub_->SegmentLive(&context);
  std::thread writer([&] {
    for (int t = 0; t < kLive; ++t) {
      if (!stream->Write(Live(f1, t, t == 0 ? kReference : ""))) break;
    }
    stream->WritesDone();
  });
  v1::FrameSegmentation reply;
  int received = 0, most_queued = 0;
  while (stream->Read(&reply)) {
    EXPECT_EQ(reply.index(), received);
    EXPECT_LE(reply.frames_queued(), kBound);
    most_queued = std::max(most_queued, reply.frames_queued());
    ++received;
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  }
  writer.join();
  EXPECT_TRUE(stream->Finish().ok());
  done = true;
  watcher.join();
  EXPECT_EQ(received, kLive);
  EXPECT_EQ(most_queued, kBound);  // The option is the bound, and reached.
  EXPECT_LE(most.load(), kBound);
  EXPECT_GE(most.load(), 1);
  EXPECT_EQ(LiveQueueDepth(), 0);
}

TEST_F(LiveQueueTest, CancelledCallReleasesItsFrames) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StoreReference(data);
  const std::string f1 = ReadBytes(FramePath(data, 1));
  grpc::ClientContext context;
  auto stream = stub_->SegmentLive(&context);
  ASSERT_TRUE(stream->Write(Live(f1, 0, kReference)));
  for (int t = 1; t < 4; ++t) ASSERT_TRUE(stream->Write(Live(f1, t)));
  v1::FrameSegmentation reply;
  ASSERT_TRUE(stream->Read(&reply));
  context.TryCancel();
  while (stream->Read(&reply)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  // The worker gives the frames it held back when it ends the call; wait
  // for that (a stuck worker fails the test by the deadline).
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (LiveQueueDepth() != 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(LiveQueueDepth(), 0);
}

}  // namespace
}  // namespace transeg::server
