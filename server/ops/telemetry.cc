#include "server/ops/telemetry.h"

#include <chrono>
#include <string>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "google/protobuf/descriptor.h"
#include "grpcpp/server_context.h"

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
// Any path that is not one of `known` gets the one label pair
// {service="unknown", method="unknown"}: clients choose paths, and each new
// one would otherwise be a new series (unbounded cardinality).
prometheus::Labels MethodLabels(absl::string_view full_method,
                                const absl::flat_hash_set<std::string>& known) {
  if (!known.contains(full_method)) {
    return {{"service", "unknown"}, {"method", "unknown"}};
  }
  absl::string_view name = full_method;
  name.remove_prefix(1);  // the leading '/' every known path has
  const size_t slash = name.find('/');
  return {{"service", std::string(name.substr(0, slash))},
          {"method", std::string(name.substr(slash + 1))}};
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

// A client's own timer ends its call at the deadline and tells the server
// with a cancel, which may arrive a little before the server's copy of the
// deadline (computed from grpc-timeout when the call reached it): a cancel
// this close to the deadline is the deadline's.
constexpr std::chrono::milliseconds kDeadlineSlack(250);

// Times one RPC from the creation of its interceptor (call start) to its
// end, records the code it ended with, and counts streaming RPCs while they
// live (the interceptor is destroyed with the call).
//
// The end is the later of two hooks: PRE_SEND_STATUS (the handler's status)
// and POST_RECV_CLOSE (gRPC's word on whether the call completed or was
// cancelled). A call the client cancelled, whose deadline passed, or that
// gRPC broke off (connection lost) is cancelled whatever status the handler
// then sends: it is recorded DEADLINE_EXCEEDED when the deadline has passed,
// else CANCELLED, never the handler's OK.
class RpcTimingInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcTimingInterceptor(ServerMetrics* metrics,
                       grpc::experimental::ServerRpcInfo* info,
                       prometheus::Labels labels, bool streaming)
      : metrics_(metrics),
        info_(info),
        labels_(std::move(labels)),
        streaming_(streaming),
        start_(std::chrono::steady_clock::now()) {
    if (streaming_) metrics_->AddActiveStream(labels_, +1);
  }
  ~RpcTimingInterceptor() override {
    // Both hooks normally run first; a call torn down without one of them
    // is still recorded, with what is known.
    Record(/*status_sent=*/false, /*closed=*/false, /*force=*/true);
    if (streaming_) metrics_->AddActiveStream(labels_, -1);
  }

  void Intercept(
      grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(
            InterceptionHookPoints::PRE_SEND_STATUS)) {
      {
        absl::MutexLock lock(&mu_);
        sent_code_ = methods->GetSendStatus().error_code();
      }
      Record(/*status_sent=*/true, /*closed=*/false, /*force=*/false);
    }
    if (methods->QueryInterceptionHookPoint(
            InterceptionHookPoints::POST_RECV_CLOSE)) {
      // From POST_RECV_CLOSE on, gRPC knows whether the call was
      // cancelled; a deadline cancels the call the moment it passes. Only
      // a callback-API context may be asked here: a sync one (gRPC's own
      // health Check) answers IsCancelled by plucking this very hook's
      // completion again, which recurses until the stack overflows. Every
      // transeg method and health Watch are callback calls.
      const grpc::ServerContextBase* context = info_->server_context();
      const bool cancelled = dynamic_cast<const grpc::CallbackServerContext*>(
                                 context) != nullptr &&
                             context->IsCancelled();
      const bool deadline_passed =
          std::chrono::system_clock::now() + kDeadlineSlack >=
          context->deadline();
      {
        absl::MutexLock lock(&mu_);
        cancelled_ = cancelled;
        deadline_passed_ = deadline_passed;
      }
      Record(/*status_sent=*/false, /*closed=*/true, /*force=*/false);
    }
    methods->Proceed();
  }

 private:
  void Record(bool status_sent, bool closed, bool force) {
    grpc::StatusCode code;
    {
      absl::MutexLock lock(&mu_);
      status_sent_ |= status_sent;
      closed_ |= closed;
      if (recorded_ || !(force || (status_sent_ && closed_))) return;
      if (!status_sent_ && !closed_) return;  // never started: nothing ended
      recorded_ = true;
      code = sent_code_;
      if (cancelled_) {
        code = deadline_passed_ ? grpc::StatusCode::DEADLINE_EXCEEDED
                                : grpc::StatusCode::CANCELLED;
      }
    }
    const std::chrono::duration<double> elapsed =
        std::chrono::steady_clock::now() - start_;
    metrics_->ObserveRpc(labels_, code, elapsed.count());
  }

  ServerMetrics* const metrics_;
  grpc::experimental::ServerRpcInfo* const info_;
  const prometheus::Labels labels_;
  const bool streaming_;
  const std::chrono::steady_clock::time_point start_;
  absl::Mutex mu_;
  bool status_sent_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool deadline_passed_ ABSL_GUARDED_BY(mu_) = false;
  bool recorded_ ABSL_GUARDED_BY(mu_) = false;
  grpc::StatusCode sent_code_ ABSL_GUARDED_BY(mu_) = grpc::StatusCode::UNKNOWN;
};

class RpcTimingInterceptorFactory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  RpcTimingInterceptorFactory(ServerMetrics* metrics,
                              absl::flat_hash_set<std::string> known)
      : metrics_(metrics), known_(std::move(known)) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    // info->method() of a path no service registered points into the
    // call's own buffers, freed before the interceptor: it is read here,
    // once, and only the labels are kept.
    const char* method = info->method();
    prometheus::Labels labels = MethodLabels(
        method == nullptr ? absl::string_view() : absl::string_view(method),
        known_);
    const bool streaming =
        info->type() != grpc::experimental::ServerRpcInfo::Type::UNARY;
    return new RpcTimingInterceptor(metrics_, info, std::move(labels),
                                    streaming);
  }

 private:
  ServerMetrics* const metrics_;
  const absl::flat_hash_set<std::string> known_;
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
                           .Register(*registry_)) {
  // Both series exist from the start, at 0 when no token check runs
  // (--auth_config unset): a dashboard shows 0, not "no data".
  auth_rejections_.Add({{"code", CodeName(grpc::StatusCode::UNAUTHENTICATED)}});
  auth_rejections_.Add(
      {{"code", CodeName(grpc::StatusCode::PERMISSION_DENIED)}});
}

void ServerMetrics::ObserveRpc(prometheus::Labels labels, grpc::StatusCode code,
                               double seconds) {
  labels["code"] = CodeName(code);
  static const prometheus::Histogram::BucketBoundaries kBuckets = RpcBuckets();
  rpc_duration_.Add(labels, kBuckets).Observe(seconds);
  if (code != grpc::StatusCode::OK) rpc_errors_.Add(labels).Increment();
}

void ServerMetrics::AddActiveStream(const prometheus::Labels& labels,
                                    int delta) {
  active_streams_.Add(labels).Increment(delta);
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
ServerMetrics::NewRpcInterceptorFactory(
    const std::vector<std::string>& method_paths) {
  return std::make_unique<RpcTimingInterceptorFactory>(
      this, absl::flat_hash_set<std::string>(method_paths.begin(),
                                             method_paths.end()));
}

absl::StatusOr<std::vector<std::string>> MethodPaths(
    const std::string& service_full_name) {
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          service_full_name);
  if (service == nullptr) {
    return absl::NotFoundError(absl::StrCat("service ", service_full_name,
                                            " is not in the descriptor pool"));
  }
  std::vector<std::string> paths;
  for (int i = 0; i < service->method_count(); ++i) {
    paths.push_back(
        absl::StrCat("/", service_full_name, "/", service->method(i)->name()));
  }
  return paths;
}

}  // namespace transeg::server
