#include "server/telemetry.h"

#include <chrono>
#include <string>

#include "absl/strings/string_view.h"

namespace transeg::server {
namespace {

// Buckets from 1 ms to ~17 min: unary calls are milliseconds, upload and
// propagation streams run for minutes.
prometheus::Histogram::BucketBoundaries RpcBuckets() {
  prometheus::Histogram::BucketBoundaries buckets;
  for (double b = 0.001; b < 1100.0; b *= 2.0) buckets.push_back(b);
  return buckets;
}

// Buckets from 1 ms to ~65 s for per-frame work (selection runs, one
// propagated frame, one live frame): the builtin extractor is milliseconds,
// a ViT forward pass on CPU seconds.
prometheus::Histogram::BucketBoundaries FrameBuckets() {
  prometheus::Histogram::BucketBoundaries buckets;
  for (double b = 0.001; b < 70.0; b *= 2.0) buckets.push_back(b);
  return buckets;
}

// "/transeg.v1.LabellingService/UploadSequence" -> service, method labels.
prometheus::Labels MethodLabels(const char* full_method) {
  absl::string_view name(full_method == nullptr ? "" : full_method);
  if (!name.empty() && name.front() == '/') name.remove_prefix(1);
  const size_t slash = name.find('/');
  return {{"service", std::string(name.substr(0, slash))},
          {"method", slash == absl::string_view::npos
                         ? std::string()
                         : std::string(name.substr(slash + 1))}};
}

const char* CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    default:
      return "UNKNOWN";
  }
}

// Times one RPC from the creation of its interceptor (call start) to the
// moment its status is sent, and counts streaming RPCs while they live (the
// interceptor is destroyed with the call).
class RpcTimingInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcTimingInterceptor(ServerMetrics* metrics, const char* method,
                       bool streaming)
      : metrics_(metrics),
        method_(method),
        streaming_(streaming),
        start_(std::chrono::steady_clock::now()) {
    if (streaming_) metrics_->AddActiveStream(method_, +1);
  }
  ~RpcTimingInterceptor() override {
    if (streaming_) metrics_->AddActiveStream(method_, -1);
  }

  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const std::chrono::duration<double> elapsed =
          std::chrono::steady_clock::now() - start_;
      metrics_->ObserveRpc(method_, methods->GetSendStatus().error_code(),
                           elapsed.count());
    }
    methods->Proceed();
  }

 private:
  ServerMetrics* const metrics_;
  const char* const method_;
  const bool streaming_;
  const std::chrono::steady_clock::time_point start_;
};

class RpcTimingInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RpcTimingInterceptorFactory(ServerMetrics* metrics)
      : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    const bool streaming =
        info->type() != grpc::experimental::ServerRpcInfo::Type::UNARY;
    return new RpcTimingInterceptor(metrics_, info->method(), streaming);
  }

 private:
  ServerMetrics* const metrics_;
};

}  // namespace

ServerMetrics::ServerMetrics()
    : registry_(std::make_shared<prometheus::Registry>()),
      rpc_duration_(prometheus::BuildHistogram()
                        .Name("transeg_rpc_duration_seconds")
                        .Help("Time from the start of an RPC to its status, by "
                              "method and code.")
                        .Register(*registry_)),
      rpc_errors_(prometheus::BuildCounter()
                      .Name("transeg_rpc_errors_total")
                      .Help("RPCs that ended with a code other than OK, by "
                            "method and code.")
                      .Register(*registry_)),
      active_streams_(prometheus::BuildGauge()
                          .Name("transeg_active_streams")
                          .Help("Streaming RPCs in flight, by method.")
                          .Register(*registry_)),
      frames_ingested_(prometheus::BuildCounter()
                           .Name("transeg_frames_ingested_total")
                           .Help("Frames newly stored by uploads (re-sent "
                                 "duplicates excluded).")
                           .Register(*registry_)
                           .Add({})),
      ingested_bytes_(
          prometheus::BuildCounter()
              .Name("transeg_ingested_bytes_total")
              .Help("Encoded bytes of the frames newly stored by uploads.")
              .Register(*registry_)
              .Add({})),
      model_inference_(prometheus::BuildHistogram()
                           .Name("transeg_model_inference_seconds")
                           .Help("Time of one feature-extraction forward pass, "
                                 "by model.")
                           .Register(*registry_)),
      masks_stored_(prometheus::BuildCounter()
                        .Name("transeg_masks_stored_total")
                        .Help("Label maps newly stored or replaced, by kind.")
                        .Register(*registry_)),
      selection_seconds_(prometheus::BuildHistogram()
                             .Name("transeg_selection_seconds")
                             .Help("Time to compute one selection run's picks.")
                             .Register(*registry_)
                             .Add({}, FrameBuckets())),
      frames_picked_(prometheus::BuildCounter()
                         .Name("transeg_frames_picked_total")
                         .Help("Frames picked for annotation by selection.")
                         .Register(*registry_)
                         .Add({})),
      propagated_frames_(prometheus::BuildCounter()
                             .Name("transeg_propagated_frames_total")
                             .Help("Frames segmented by Propagate, by mode.")
                             .Register(*registry_)),
      propagation_frame_seconds_(
          prometheus::BuildHistogram()
              .Name("transeg_propagation_frame_seconds")
              .Help("Compute time of one propagated frame, by mode.")
              .Register(*registry_)),
      live_latency_(prometheus::BuildHistogram()
                        .Name("transeg_live_latency_seconds")
                        .Help("SegmentLive: from reading a frame to handing "
                              "its label map to gRPC.")
                        .Register(*registry_)
                        .Add({}, FrameBuckets())),
      live_frames_(prometheus::BuildCounter()
                       .Name("transeg_live_frames_total")
                       .Help("Frames segmented by SegmentLive.")
                       .Register(*registry_)
                       .Add({})),
      queue_depth_(prometheus::BuildGauge()
                       .Name("transeg_queue_depth")
                       .Help("Items waiting in a bounded server queue.")
                       .Register(*registry_)),
      auth_rejections_(prometheus::BuildCounter()
                           .Name("transeg_auth_rejections_total")
                           .Help("Calls refused by the bearer-token check, "
                                 "by code.")
                           .Register(*registry_)) {}

void ServerMetrics::ObserveRpc(const char* full_method, grpc::StatusCode code,
                               double seconds) {
  prometheus::Labels labels = MethodLabels(full_method);
  labels["code"] = CodeName(code);
  static const prometheus::Histogram::BucketBoundaries kBuckets = RpcBuckets();
  rpc_duration_.Add(labels, kBuckets).Observe(seconds);
  if (code != grpc::StatusCode::OK) rpc_errors_.Add(labels).Increment();
}

void ServerMetrics::AddActiveStream(const char* full_method, int delta) {
  active_streams_.Add(MethodLabels(full_method)).Increment(delta);
}

void ServerMetrics::AddIngestedFrame(int64_t encoded_bytes) {
  frames_ingested_.Increment();
  ingested_bytes_.Increment(static_cast<double>(encoded_bytes));
}

void ServerMetrics::ObserveInference(const std::string& model, double seconds) {
  static const prometheus::Histogram::BucketBoundaries kBuckets =
      FrameBuckets();
  model_inference_.Add({{"model", model}}, kBuckets).Observe(seconds);
}

void ServerMetrics::AddStoredMask(const char* kind) {
  masks_stored_.Add({{"kind", kind}}).Increment();
}

void ServerMetrics::ObserveSelection(double seconds, int64_t frames_picked) {
  selection_seconds_.Observe(seconds);
  frames_picked_.Increment(static_cast<double>(frames_picked));
}

void ServerMetrics::ObservePropagatedFrame(const char* mode, double seconds) {
  static const prometheus::Histogram::BucketBoundaries kBuckets =
      FrameBuckets();
  propagated_frames_.Add({{"mode", mode}}).Increment();
  propagation_frame_seconds_.Add({{"mode", mode}}, kBuckets).Observe(seconds);
}

void ServerMetrics::ObserveLiveFrame(double seconds) {
  live_latency_.Observe(seconds);
  live_frames_.Increment();
}

void ServerMetrics::AddQueueDepth(const char* queue, int delta) {
  queue_depth_.Add({{"queue", queue}}).Increment(delta);
}

void ServerMetrics::AddAuthRejection(grpc::StatusCode code) {
  auth_rejections_.Add({{"code", CodeName(code)}}).Increment();
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
ServerMetrics::NewRpcInterceptorFactory() {
  return std::make_unique<RpcTimingInterceptorFactory>(this);
}

}  // namespace transeg::server
