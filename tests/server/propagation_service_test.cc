// Integration test of Propagate, GetSegmentation and Score of a stored
// sequence: the real server on 127.0.0.1:0 holding DAVIS blackswan (50
// frames), its masks of frames 0 and 49 submitted as annotations and all 50
// as ground truth; results compared bit for bit with core's
// PropagateFolder (`transeg propagate --frames`) over the same frames and
// masks.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands/local_propagation.h"
#include "core/data/ontology.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/features/feature_extractor.h"
#include "core/io/file.h"
#include "core/propagation/sequence_propagation.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr int kFrames = 50;
constexpr char kSequence[] = "blackswan";

class PropagationServiceTest : public ServerFixture {
 protected:
  void StartServerWithModels(const fs::path& model_dir) {
    ServerOptions options;
    options.model_dir = model_dir;
    StartServer(options);
  }

  // The fixture's sequence: 50 frames, annotations 0 and 49, ground truth
  // everywhere.
  void StoreFixtureSequence(const fs::path& data) {
    UploadBlackswan(data, kSequence, kFrames);
    SubmitBlackswanMasks(data, kSequence, {0, kFrames - 1});
    SubmitBlackswanMasks(data, kSequence, FirstFrames(kFrames),
                         v1::MASK_KIND_GROUND_TRUTH);
  }

  grpc::Status Propagate(const v1::PropagateRequest& request,
                         std::vector<v1::FrameSegmentation>* out) {
    grpc::ClientContext context;
    auto reader = segmentation_->Propagate(&context, request);
    v1::FrameSegmentation message;
    while (reader->Read(&message)) out->push_back(message);
    return reader->Finish();
  }

  grpc::Status GetSegmentation(const std::string& sequence,
                               std::vector<v1::FrameSegmentation>* out) {
    grpc::ClientContext context;
    v1::GetSegmentationRequest request;
    request.set_sequence_id(sequence);
    auto reader = segmentation_->GetSegmentation(&context, request);
    v1::FrameSegmentation message;
    while (reader->Read(&message)) out->push_back(message);
    return reader->Finish();
  }

  grpc::Status Score(const v1::ScoreRequest& request, v1::ScoreReport* out) {
    grpc::ClientContext context;
    return segmentation_->Score(&context, request, out);
  }

  static v1::PropagateRequest Request(v1::PropagationMode mode,
                                      int short_side) {
    v1::PropagateRequest request;
    request.set_sequence_id(kSequence);
    request.set_mode(mode);
    request.set_short_side(short_side);
    return request;
  }
};

cv::Mat Ids(const std::string& png) {
  absl::StatusOr<cv::Mat> ids =
      data::DecodeLabelMap(png, *data::Ontology::FindBuiltin("davis"));
  EXPECT_TRUE(ids.ok()) << ids.status();
  return ids.ok() ? *ids : cv::Mat();
}

TEST_F(PropagationServiceTest, StreamsEveryFrameInOrderAsCorePropagates) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartServer();
  StoreFixtureSequence(data);
  // The same frames and masks as a folder, for core's own runner.
  const fs::path frames = dir_.path() / "frames";
  const fs::path masks = dir_.path() / "masks";
  fs::create_directories(frames);
  fs::create_directories(masks);
  for (int i = 0; i < kFrames; ++i) {
    fs::copy_file(BlackswanFramePath(data, i),
                  frames / BlackswanFramePath(data, i).filename());
  }
  for (int i : {0, kFrames - 1}) {
    fs::copy_file(BlackswanMaskPath(data, i),
                  masks / BlackswanMaskPath(data, i).filename());
  }
  auto extractor = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());

  // DINO's method named (forward and bidirectional), the flow-guided one
  // named, and the default: core's PropagateFolder with the extractor's
  // default method (flow-guided for builtin).
  const std::pair<v1::PropagationMode, v1::PropagationMethod> runs[] = {
      {v1::PROPAGATION_MODE_FORWARD, v1::PROPAGATION_METHOD_DINO},
      {v1::PROPAGATION_MODE_BIDIRECTIONAL, v1::PROPAGATION_METHOD_DINO},
      {v1::PROPAGATION_MODE_FORWARD, v1::PROPAGATION_METHOD_FLOW_GUIDED},
      {v1::PROPAGATION_MODE_FORWARD, v1::PROPAGATION_METHOD_UNSPECIFIED}};
  std::map<v1::PropagationMethod, std::vector<std::string>> forward_pngs;
  for (const auto& [mode, method] : runs) {
    SCOPED_TRACE(absl::StrCat(v1::PropagationMode_Name(mode), " ",
                              v1::PropagationMethod_Name(method)));
    std::vector<v1::FrameSegmentation> results;
    v1::PropagateRequest request = Request(mode, 240);
    request.set_method(method);
    const grpc::Status status = Propagate(request, &results);
    ASSERT_TRUE(status.ok()) << status.error_message();
    ASSERT_EQ(results.size(), static_cast<size_t>(kFrames));

    client::PropagateFolderOptions options;
    options.keyframes = {0, kFrames - 1};
    options.short_side = 240;
    options.mode = mode == v1::PROPAGATION_MODE_FORWARD
                       ? propagation::PropagationMode::kForward
                       : propagation::PropagationMode::kBidirectional;
    if (method == v1::PROPAGATION_METHOD_FLOW_GUIDED) {
      options.method = propagation::PropagationMethod::kFlowGuided;
    } else if (method == v1::PROPAGATION_METHOD_DINO) {
      options.method = propagation::PropagationMethod::kDino;
    } else {
      options.method = propagation::DefaultPropagationMethod(**extractor);
    }
    const fs::path out =
        dir_.path() / absl::StrCat(v1::PropagationMode_Name(mode), "-",
                                   v1::PropagationMethod_Name(method));
    auto core =
        client::PropagateFolder(frames, masks, out, **extractor, options);
    ASSERT_TRUE(core.ok()) << core.status();

    for (int i = 0; i < kFrames; ++i) {
      const v1::FrameSegmentation& r = results[i];
      EXPECT_EQ(r.sequence_id(), kSequence);
      EXPECT_EQ(r.index(), i);
      EXPECT_EQ(r.frames_done(), i + 1);
      EXPECT_EQ(r.frames_total(), kFrames);
      EXPECT_EQ(r.model(), "builtin");
      EXPECT_EQ(r.ontology(), "davis");
      EXPECT_EQ(r.keyframe(), i == 0 || i == kFrames - 1);
      EXPECT_GE(r.confidence(), 0.0);
      EXPECT_LE(r.confidence(), 1.0);
      EXPECT_NEAR(r.confidence(), core->confidence[i], 1e-6);
      // Bidirectional from frames 0 and kFrames - 1: every other frame
      // carries the two passes' disagreement, as the core computed it.
      ASSERT_EQ(r.has_disagreement(), core->disagreement[i].has_value());
      EXPECT_EQ(r.has_disagreement(),
                mode == v1::PROPAGATION_MODE_BIDIRECTIONAL && !r.keyframe());
      if (r.has_disagreement()) {
        EXPECT_NEAR(r.disagreement(), *core->disagreement[i], 1e-7);
      }
      EXPECT_GT(r.seconds(), 0.0);
      EXPECT_EQ(r.labels().width(), 854);
      EXPECT_EQ(r.labels().height(), 480);
      const cv::Mat served = Ids(r.labels().png());
      auto expected = data::ReadLabelMap(core->outputs[i],
                                         *data::Ontology::FindBuiltin("davis"));
      ASSERT_TRUE(expected.ok()) << expected.status();
      ASSERT_EQ(served.size(), expected->size());
      EXPECT_EQ(cv::countNonZero(served != *expected), 0) << "frame " << i;
    }
    // Stored: GetSegmentation returns the same bytes.
    std::vector<v1::FrameSegmentation> stored;
    const grpc::Status got = GetSegmentation(kSequence, &stored);
    ASSERT_TRUE(got.ok()) << got.error_message();
    ASSERT_EQ(stored.size(), static_cast<size_t>(kFrames));
    for (int i = 0; i < kFrames; ++i) {
      EXPECT_EQ(stored[i].index(), i);
      EXPECT_EQ(stored[i].labels().png(), results[i].labels().png());
      EXPECT_EQ(stored[i].model(), "builtin");
      EXPECT_EQ(stored[i].frames_done(), i + 1);
      EXPECT_FLOAT_EQ(stored[i].confidence(), results[i].confidence());
      EXPECT_FALSE(stored[i].has_disagreement());
    }
    if (mode == v1::PROPAGATION_MODE_FORWARD) {
      for (const v1::FrameSegmentation& r : results) {
        forward_pngs[method].push_back(r.labels().png());
      }
    }
  }
  // Unspecified is FLOW_GUIDED for the builtin extractor, byte for byte,
  // and not DINO's maps.
  EXPECT_EQ(forward_pngs[v1::PROPAGATION_METHOD_UNSPECIFIED],
            forward_pngs[v1::PROPAGATION_METHOD_FLOW_GUIDED]);
  EXPECT_NE(forward_pngs[v1::PROPAGATION_METHOD_UNSPECIFIED],
            forward_pngs[v1::PROPAGATION_METHOD_DINO]);
}

// A ViT of the model directory: named in every result, and the same maps
// as core's runner over the same weights; with no method named, DINO's
// (the default for a ViT).
TEST_F(PropagationServiceTest, ViTModelOfTheModelDirectory) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const fs::path weights = "tests/testdata/vit/mini_dino.safetensors";
  const fs::path models = dir_.path() / "models";
  fs::create_directories(models);
  fs::copy_file(weights, models / "mini.safetensors");
  StartServerWithModels(models);
  constexpr int kCount = 6;
  UploadBlackswan(data, kSequence, kCount);
  SubmitBlackswanMasks(data, kSequence, {0});
  v1::PropagateRequest request = Request(v1::PROPAGATION_MODE_FORWARD, 64);
  request.set_model("mini");
  std::vector<v1::FrameSegmentation> results;
  const grpc::Status status = Propagate(request, &results);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(results.size(), static_cast<size_t>(kCount));

  const fs::path frames = dir_.path() / "frames";
  const fs::path masks = dir_.path() / "masks";
  fs::create_directories(frames);
  fs::create_directories(masks);
  for (int i = 0; i < kCount; ++i) {
    fs::copy_file(BlackswanFramePath(data, i),
                  frames / BlackswanFramePath(data, i).filename());
  }
  fs::copy_file(BlackswanMaskPath(data, 0),
                masks / BlackswanMaskPath(data, 0).filename());
  auto extractor = features::CreateFeatureExtractor(weights.string());
  ASSERT_TRUE(extractor.ok()) << extractor.status();
  client::PropagateFolderOptions options;
  options.short_side = 64;
  options.method = propagation::PropagationMethod::kDino;
  auto core = client::PropagateFolder(frames, masks, dir_.path() / "out",
                                      **extractor, options);
  ASSERT_TRUE(core.ok()) << core.status();
  for (int i = 0; i < kCount; ++i) {
    EXPECT_EQ(results[i].model(), "mini");
    auto expected = data::ReadLabelMap(core->outputs[i],
                                       *data::Ontology::FindBuiltin("davis"));
    ASSERT_TRUE(expected.ok());
    EXPECT_EQ(cv::countNonZero(Ids(results[i].labels().png()) != *expected), 0)
        << "frame " << i;
  }
}

TEST_F(PropagationServiceTest, StoredResultsSurviveARestartAndScore) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartServer();
  StoreFixtureSequence(data);
  std::vector<v1::FrameSegmentation> results;
  const grpc::Status status =
      Propagate(Request(v1::PROPAGATION_MODE_BIDIRECTIONAL, 0), &results);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(results.size(), static_cast<size_t>(kFrames));

  StartServer();  // Same data directory.
  std::vector<v1::FrameSegmentation> stored;
  ASSERT_TRUE(GetSegmentation(kSequence, &stored).ok());
  ASSERT_EQ(stored.size(), static_cast<size_t>(kFrames));
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(stored[i].labels().png(), results[i].labels().png());
  }

  // The same pairs sent in the call.
  v1::ScoreRequest pairs;
  for (int i = 0; i < kFrames; ++i) {
    v1::LabelPair* pair = pairs.mutable_pairs()->add_pairs();
    pair->set_name(absl::StrCat(i));
    *pair->mutable_prediction() = results[i].labels();
    pair->mutable_ground_truth()->set_width(854);
    pair->mutable_ground_truth()->set_height(480);
    pair->mutable_ground_truth()->set_png(
        *io::ReadFileBytes(BlackswanMaskPath(data, i)));
  }
  for (v1::Metric metric : {v1::METRIC_JF, v1::METRIC_MIOU}) {
    SCOPED_TRACE(v1::Metric_Name(metric));
    v1::ScoreRequest by_sequence;
    by_sequence.set_sequence_id(kSequence);
    by_sequence.set_metric(metric);
    v1::ScoreReport from_store, from_pairs;
    grpc::Status scored = Score(by_sequence, &from_store);
    ASSERT_TRUE(scored.ok()) << scored.error_message();
    pairs.set_metric(metric);
    pairs.set_ontology("davis");
    scored = Score(pairs, &from_pairs);
    ASSERT_TRUE(scored.ok()) << scored.error_message();
    EXPECT_EQ(from_store.SerializeAsString(), from_pairs.SerializeAsString());
    if (metric == v1::METRIC_JF) {
      EXPECT_EQ(from_store.frames(), kFrames - 2);
      EXPECT_GT(from_store.j_and_f(), 0.85);
      std::printf(
          "blackswan bidirectional (keyframes 0, 49), builtin, "
          "short side 480: J&F %.4f (J %.4f, F %.4f)\n",
          from_store.j_and_f(), from_store.j().mean(), from_store.f().mean());
    } else {
      EXPECT_EQ(from_store.frames(), kFrames);
      std::printf("blackswan bidirectional: mIoU %.4f over %d classes\n",
                  from_store.miou(), from_store.per_class_size());
    }
  }
}

TEST_F(PropagationServiceTest, CancellationStopsTheWork) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartServer();
  StoreFixtureSequence(data);
  int read = 0;
  const auto start = std::chrono::steady_clock::now();
  {
    grpc::ClientContext context;
    auto reader = segmentation_->Propagate(
        &context, Request(v1::PROPAGATION_MODE_FORWARD, 0));
    v1::FrameSegmentation message;
    while (read < 3 && reader->Read(&message)) ++read;
    context.TryCancel();
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  ASSERT_EQ(read, 3);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  // Give a worker that did not stop the time to run on, then count what it
  // stored: the frames sent, those queued, and the one in progress at most.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  std::vector<v1::FrameSegmentation> stored;
  ASSERT_TRUE(GetSegmentation(kSequence, &stored).ok());
  EXPECT_LE(stored.size(), 3u + 2u + 1u);
  EXPECT_LT(seconds, 30.0);
  std::printf(
      "cancelled after 3 frames: %zu of %d frames stored, call %.2f s\n",
      stored.size(), kFrames, seconds);
  // The server still serves: a full run now.
  std::vector<v1::FrameSegmentation> results;
  EXPECT_TRUE(
      Propagate(Request(v1::PROPAGATION_MODE_FORWARD, 120), &results).ok());
  EXPECT_EQ(results.size(), static_cast<size_t>(kFrames));
}

// Server shutdown cancels a run in flight after the drain: the worker stops,
// the server's destructor returns, the stored predictions stay readable.
TEST_F(PropagationServiceTest, ShutdownDuringARunStopsTheWorker) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartServer();
  StoreFixtureSequence(data);
  grpc::ClientContext context;
  auto reader = segmentation_->Propagate(
      &context, Request(v1::PROPAGATION_MODE_BIDIRECTIONAL, 0));
  v1::FrameSegmentation message;
  ASSERT_TRUE(reader->Read(&message));
  const auto start = std::chrono::steady_clock::now();
  server_.reset();  // Shutdown with a 5 s drain, then Wait.
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  while (reader->Read(&message)) {
  }
  EXPECT_FALSE(reader->Finish().ok());
  EXPECT_LT(seconds, 30.0);
  StartServer();
  std::vector<v1::FrameSegmentation> stored;
  ASSERT_TRUE(GetSegmentation(kSequence, &stored).ok());
  EXPECT_GE(stored.size(), 1u);
  EXPECT_LT(stored.size(), static_cast<size_t>(kFrames));
  std::printf(
      "shutdown during a run: server gone after %.2f s, %zu of %d "
      "frames stored\n",
      seconds, stored.size(), kFrames);
}

TEST_F(PropagationServiceTest, BadInputsGetTheirCodes) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  StartServer();
  UploadBlackswan(data, kSequence, 5);
  UploadBlackswan(data, "bare", 2);
  SubmitBlackswanMasks(data, kSequence, {0});

  struct Case {
    const char* what;
    v1::PropagateRequest request;
    grpc::StatusCode code;
    const char* message;
  };
  std::vector<Case> cases;
  auto request = [](const std::string& sequence) {
    v1::PropagateRequest r;
    r.set_sequence_id(sequence);
    r.set_short_side(120);
    return r;
  };
  cases.push_back({"unknown sequence", request("nope"),
                   grpc::StatusCode::NOT_FOUND, "nope"});
  Case model{"unknown model", request(kSequence), grpc::StatusCode::NOT_FOUND,
             "vit_huge"};
  model.request.set_model("vit_huge");
  cases.push_back(model);
  Case method{"unknown method", request(kSequence),
              grpc::StatusCode::INVALID_ARGUMENT, "unknown propagation method"};
  method.request.set_method(static_cast<v1::PropagationMethod>(9));
  cases.push_back(method);
  cases.push_back({"no masks", request("bare"),
                   grpc::StatusCode::FAILED_PRECONDITION,
                   "no annotation masks"});
  Case unmasked{"keyframe without mask", request(kSequence),
                grpc::StatusCode::FAILED_PRECONDITION, "blackswan/3"};
  unmasked.request.add_keyframes(3);
  cases.push_back(unmasked);
  Case outside{"keyframe not stored", request(kSequence),
               grpc::StatusCode::OUT_OF_RANGE, "blackswan/99"};
  outside.request.add_keyframes(99);
  cases.push_back(outside);
  Case topk{"negative topk", request(kSequence),
            grpc::StatusCode::INVALID_ARGUMENT, "topk -1"};
  topk.request.set_topk(-1);
  cases.push_back(topk);
  Case temperature{"negative temperature", request(kSequence),
                   grpc::StatusCode::INVALID_ARGUMENT, "temperature"};
  temperature.request.set_temperature(-0.5);
  cases.push_back(temperature);
  Case side{"negative short side", request(kSequence),
            grpc::StatusCode::INVALID_ARGUMENT, "short_side"};
  side.request.set_short_side(-2);
  cases.push_back(side);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    std::vector<v1::FrameSegmentation> results;
    const grpc::Status status = Propagate(c.request, &results);
    EXPECT_EQ(status.error_code(), c.code) << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr(c.message));
    EXPECT_TRUE(results.empty());
  }

  // Nothing stored yet: GetSegmentation and Score say so.
  std::vector<v1::FrameSegmentation> stored;
  grpc::Status status = GetSegmentation(kSequence, &stored);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(GetSegmentation("nope", &stored).error_code(),
            grpc::StatusCode::NOT_FOUND);
  v1::ScoreRequest score;
  score.set_sequence_id(kSequence);
  v1::ScoreReport report;
  status = Score(score, &report);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(status.error_message(), HasSubstr("no predictions"));
  score.set_sequence_id("nope");
  EXPECT_EQ(Score(score, &report).error_code(), grpc::StatusCode::NOT_FOUND);

  // The server still answers: a run, then Score misses ground truth.
  std::vector<v1::FrameSegmentation> results;
  status = Propagate(request(kSequence), &results);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(results.size(), 5u);
  score.set_sequence_id(kSequence);
  status = Score(score, &report);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(status.error_message(), HasSubstr("no ground truth"));
}

}  // namespace
}  // namespace transeg::server
