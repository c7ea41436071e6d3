// SegmentLive over loopback against its floor, the same work in-process.
//
// BM_CoreLiveFrame (baseline): one SegmentLive call's work called directly
// on the benchmark's thread: the reference set loaded as the server loads it
// (JPEG and mask decode, features, LabelPropagator::SetReferences; not the
// store's reads), then kFrames frames each through JPEG decode, DAVIS
// resize, features, LabelPropagator::Push and PNG encode. One iteration is
// one call, as in BM_SegmentLive, so both propagate the same frames with
// the same FIFO of past frames (iterations of one frame each, as before,
// ran frames 1-6 of each repetition at the default --benchmark_min_time on
// the development machine, from contexts of 2 to 7 frames where a call's
// average 7.6: cheaper frames than a call's). Both report time per call:
// per frame is time / kFrames.
// BM_SegmentLive/F: one SegmentLive call over 127.0.0.1 streaming kFrames
// frames while a second thread reads; F = 0 sends as fast as flow control
// allows (throughput; latency then includes the wait in the bounded queue),
// F > 0 paces the frames at F a second like a camera (latency of a robot
// that does not overload the server). Counters: frames/s and latency p50 /
// p99 (frame handed to the stream -> its result read back).
// Both report process CPU time (the server runs in this process), which the
// other jobs on the shared machine disturb less than wall time.
//
// Reference set: DAVIS blackswan frames 0 and 25 with their masks; live
// frames 1..kFrames. Run from the repository root (sample data at
// ../shared/data or $TRANSEG_SAMPLE_DATA).
//
// --model=FILE: both benchmarks use that ViT weight file (.safetensors or
// .pth, e.g. tests/testdata/vit/mini_dino.safetensors) instead of the
// builtin extractor, 1 thread as the server's default; the server serves it
// from a model directory.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "benchmark/benchmark.h"
#include "core/data/ontology.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/image.h"
#include "core/propagation/label_propagator.h"
#include "core/propagation/sequence_propagation.h"
#include "core/util/temp_dir.h"
#include "grpcpp/grpcpp.h"
#include "opencv2/imgcodecs.hpp"
#include "server/server.h"
#include "tests/bench/bench_sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kFrames = 20;
const std::vector<int> kReferences = {0, 25};

using bench::BlackswanFramePath;
using bench::BlackswanMaskPath;
using bench::Quantile;
using bench::ReadBytesOrExit;

// --model's file; empty: the builtin extractor.
std::filesystem::path g_model;

// The model name a live frame asks for: the file's stem, as the server's
// model directory names it, or the builtin.
std::string ModelName() {
  return g_model.empty() ? std::string("builtin") : g_model.stem().string();
}

std::unique_ptr<features::FeatureExtractor> ExtractorOrExit() {
  if (g_model.empty()) return *features::BuiltinFeatureExtractor::Create();
  absl::StatusOr<std::unique_ptr<features::VitFeatureExtractor>> vit =
      features::VitFeatureExtractor::Load(g_model);
  if (!vit.ok()) {
    std::fprintf(stderr, "--model: %s\n",
                 std::string(vit.status().message()).c_str());
    std::exit(1);
  }
  return *std::move(vit);
}

features::FeatureMap Features(const features::FeatureExtractor& extractor,
                              const cv::Mat& bgr) {
  return *propagation::DavisFeatures(extractor, bgr, 480);
}

void BM_CoreLiveFrame(benchmark::State& state) {
  const std::unique_ptr<features::FeatureExtractor> extractor =
      ExtractorOrExit();
  const data::Ontology* davis = data::Ontology::FindBuiltin("davis");
  std::vector<std::string> ref_frames, ref_masks, frames;
  for (int t : kReferences) {
    ref_frames.push_back(ReadBytesOrExit(BlackswanFramePath(t)));
    ref_masks.push_back(ReadBytesOrExit(BlackswanMaskPath(t)));
  }
  for (int t = 1; t <= kFrames; ++t)
    frames.push_back(ReadBytesOrExit(BlackswanFramePath(t)));
  for (auto _ : state) {
    // The reference set, as OpenSession loads it less the store's reads.
    std::vector<features::FeatureMap> ref_features;
    std::vector<cv::Mat> ref_labels;
    for (size_t r = 0; r < ref_frames.size(); ++r) {
      ref_features.push_back(
          Features(*extractor, *io::DecodeImage(ref_frames[r])));
      ref_labels.push_back(*data::DecodeLabelMap(ref_masks[r], *davis));
    }
    auto propagator = *propagation::LabelPropagator::Create({}, {0, 1});
    if (!propagator->SetReferences(ref_features, ref_labels).ok()) {
      state.SkipWithError("SetReferences failed");
      return;
    }
    for (const std::string& frame : frames) {
      const cv::Mat bgr = *io::DecodeImage(frame);
      auto result = propagator->Push(Features(*extractor, bgr), bgr.size());
      std::vector<uchar> png;
      cv::imencode(".png", result->labels, png);
      benchmark::DoNotOptimize(png.data());
    }
  }
  // Time per call as BM_SegmentLive's; frames/s from the items.
  state.SetItemsProcessed(state.iterations() * kFrames);
}

void BM_SegmentLive(benchmark::State& state) {
  auto dir = *TempDir::Create("transeg_live_bench_");
  ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = "";
  options.data_dir = dir->path() / "store";
  if (!g_model.empty()) {
    options.model_dir = dir->path() / "models";
    std::filesystem::create_directories(options.model_dir);
    std::filesystem::copy_file(g_model, options.model_dir / g_model.filename());
  }
  std::unique_ptr<Server> server = *Server::Start(options);
  auto channel =
      grpc::CreateChannel(server->target(), grpc::InsecureChannelCredentials());
  auto labelling = v1::LabellingService::NewStub(channel);
  auto segmentation = v1::SegmentationService::NewStub(channel);
  {
    grpc::ClientContext context;
    v1::UploadSummary summary;
    auto writer = labelling->UploadSequence(&context, &summary);
    for (int t : kReferences) {
      v1::Frame frame;
      frame.set_sequence_id("reference");
      frame.set_index(t);
      frame.set_image(ReadBytesOrExit(BlackswanFramePath(t)));
      writer->Write(frame);
    }
    writer->WritesDone();
    if (!writer->Finish().ok()) state.SkipWithError("upload failed");
  }
  {
    grpc::ClientContext context;
    v1::MaskReceipt receipt;
    auto writer = labelling->SubmitMasks(&context, &receipt);
    for (int t : kReferences) {
      v1::Mask mask;
      mask.set_sequence_id("reference");
      mask.set_index(t);
      mask.mutable_labels()->set_width(854);
      mask.mutable_labels()->set_height(480);
      mask.mutable_labels()->set_png(ReadBytesOrExit(BlackswanMaskPath(t)));
      mask.set_ontology("davis");
      writer->Write(mask);
    }
    writer->WritesDone();
    if (!writer->Finish().ok()) state.SkipWithError("masks failed");
  }
  std::vector<std::string> frames;
  for (int t = 1; t <= kFrames; ++t)
    frames.push_back(ReadBytesOrExit(BlackswanFramePath(t)));

  std::vector<double> latencies;
  for (auto _ : state) {
    grpc::ClientContext context;
    auto stream = segmentation->SegmentLive(&context);
    std::mutex mu;
    std::map<int64_t, Clock::time_point> sent_at;
    const double fps = static_cast<double>(state.range(0));
    const auto start = Clock::now();
    std::thread writer([&] {
      for (int i = 0; i < kFrames; ++i) {
        if (fps > 0) {
          std::this_thread::sleep_until(
              start + std::chrono::duration_cast<Clock::duration>(
                          std::chrono::duration<double>(i / fps)));
        }
        v1::LiveFrame message;
        if (i == 0) {
          message.set_reference_sequence_id("reference");
          message.set_model(ModelName());
        }
        message.mutable_frame()->set_sequence_id("robot");
        message.mutable_frame()->set_index(i);
        message.mutable_frame()->set_image(frames[i]);
        {
          std::lock_guard<std::mutex> lock(mu);
          sent_at[i] = Clock::now();
        }
        if (!stream->Write(message)) break;
      }
      stream->WritesDone();
    });
    v1::FrameSegmentation reply;
    int received = 0;
    while (stream->Read(&reply)) {
      const auto now = Clock::now();
      std::lock_guard<std::mutex> lock(mu);
      latencies.push_back(
          std::chrono::duration<double>(now - sent_at[reply.index()]).count());
      ++received;
    }
    writer.join();
    if (!stream->Finish().ok() || received != kFrames) {
      state.SkipWithError("the stream failed");
      break;
    }
  }
  // Time per frame, so that the ratio to BM_CoreLiveFrame is the overhead.
  state.SetItemsProcessed(state.iterations() * kFrames);
  if (!latencies.empty()) {
    state.counters["latency_p50_ms"] = Quantile(latencies, 0.5) * 1e3;
    state.counters["latency_p99_ms"] = Quantile(latencies, 0.99) * 1e3;
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * kFrames),
                         benchmark::Counter::kIsRate);
}

BENCHMARK(BM_CoreLiveFrame)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);
BENCHMARK(BM_SegmentLive)
    ->Arg(0)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
}  // namespace transeg::server

int main(int argc, char** argv) {
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strncmp(argv[i], "--model=", 8) == 0) {
      transeg::server::g_model = argv[i] + 8;
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 1;
  benchmark::AddCustomContext("extractor", transeg::server::ModelName());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
