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

// Buckets from 1 ms to ~65 s: the builtin extractor takes milliseconds, a
// ViT-B/8 forward pass on a large frame tens of seconds on CPU.
prometheus::Histogram::BucketBoundaries InferenceBuckets() {
  prometheus::Histogram::BucketBoundaries buckets;
  for (double b = 0.001; b < 70.0; b *= 2.0) buckets.push_back(b);
  return buckets;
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
// moment its status is sent.
class RpcTimingInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcTimingInterceptor(ServerMetrics* metrics, const char* method)
      : metrics_(metrics),
        method_(method),
        start_(std::chrono::steady_clock::now()) {}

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
  const std::chrono::steady_clock::time_point start_;
};

class RpcTimingInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit RpcTimingInterceptorFactory(ServerMetrics* metrics)
      : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new RpcTimingInterceptor(metrics_, info->method());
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
                           .Register(*registry_)) {}

void ServerMetrics::ObserveRpc(const char* full_method, grpc::StatusCode code,
                               double seconds) {
  // "/transeg.v1.LabellingService/UploadSequence" -> service, method.
  absl::string_view name(full_method == nullptr ? "" : full_method);
  if (!name.empty() && name.front() == '/') name.remove_prefix(1);
  const size_t slash = name.find('/');
  const std::string service(name.substr(0, slash));
  const std::string method(
      slash == absl::string_view::npos ? "" : name.substr(slash + 1));
  static const prometheus::Histogram::BucketBoundaries kBuckets = RpcBuckets();
  rpc_duration_
      .Add({{"service", service}, {"method", method}, {"code", CodeName(code)}},
           kBuckets)
      .Observe(seconds);
}

void ServerMetrics::AddIngestedFrame(int64_t encoded_bytes) {
  frames_ingested_.Increment();
  ingested_bytes_.Increment(static_cast<double>(encoded_bytes));
}

void ServerMetrics::ObserveInference(const std::string& model, double seconds) {
  static const prometheus::Histogram::BucketBoundaries kBuckets =
      InferenceBuckets();
  model_inference_.Add({{"model", model}}, kBuckets).Observe(seconds);
}

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
ServerMetrics::NewRpcInterceptorFactory() {
  return std::make_unique<RpcTimingInterceptorFactory>(this);
}

}  // namespace transeg::server
