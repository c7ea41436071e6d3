// File: server/ops/telemetry.h
//
// Prometheus metrics of the server. Names follow the Prometheus conventions:
// the transeg_ prefix, base units, _total on counters, _seconds histograms,
// and no per-sequence or per-frame labels (unbounded cardinality).
// docs/metrics.md lists every family.
#ifndef TRANSEG_SERVER_OPS_TELEMETRY_H_
#define TRANSEG_SERVER_OPS_TELEMETRY_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "grpcpp/support/server_interceptor.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"

namespace transeg::server {

class ServerMetrics {
 public:
  ServerMetrics();
  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // Shared with the /metrics server (MetricsHttpServer), which serialises
  // it on each scrape.
  std::shared_ptr<prometheus::Registry> registry() const { return registry_; }

  // Records one finished RPC (and counts it as an error unless OK);
  // `method` holds its service and method labels. Called by the RPC
  // interceptor. Thread-safe.
  void ObserveRpc(prometheus::Labels method, grpc::StatusCode code,
                  double seconds);

  // Adds `delta` (+1 at the start, -1 at the end) to the streaming RPCs in
  // flight of `method` (service and method labels). Called by the RPC
  // interceptor. Thread-safe.
  void AddActiveStream(const prometheus::Labels& method, int delta);

  // Counts a frame newly stored by an upload. Thread-safe.
  void AddIngestedFrame(int64_t encoded_bytes);

  // Records one forward pass of `model` (a name from the model registry,
  // so the label set is bounded). Thread-safe.
  void ObserveInference(const std::string& model, double seconds);

  // Counts a mask newly stored or replaced; `kind` is store::MaskKindName's
  // "annotation", "ground_truth" or "prediction". Thread-safe.
  void AddStoredMask(const char* kind);

  // Records one selection run over its sequences: the time to compute the
  // picks (descriptors and sampling) and how many frames it picked.
  // Thread-safe.
  void ObserveSelection(double seconds, int64_t frames_picked);

  // Records one propagated frame of a Propagate call: `mode` is "forward"
  // or "bidirectional", `seconds` the compute time of that frame.
  // Thread-safe.
  void ObservePropagatedFrame(const char* mode, double seconds);

  // Records one live frame: `seconds` from the moment the server read it to
  // the moment its label map was handed to gRPC for sending. Thread-safe.
  void ObserveLiveFrame(double seconds);

  // Adds `delta` to the items waiting in `queue` ("live": frames read but
  // not yet segmented, over all SegmentLive streams; "propagate": results
  // computed but not yet sent). Thread-safe.
  void AddQueueDepth(const char* queue, int delta);

  // Counts a call the bearer-token check refused before any handler ran
  // (server/ops/auth.h); `code` is UNAUTHENTICATED or PERMISSION_DENIED. These
  // calls never reach the RPC interceptor, so ObserveRpc does not see them.
  // Thread-safe.
  void AddAuthRejection(grpc::StatusCode code);

  // A factory for the interceptor that times every RPC and records the code
  // it ended with (the handler's status, or CANCELLED / DEADLINE_EXCEEDED
  // for a call broken off). Calls to `method_paths` ("/package.Service/
  // Method") are labelled by service and method; every other path a client
  // calls is labelled service="unknown", method="unknown". `this` must
  // outlive the server.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
  NewRpcInterceptorFactory(const std::vector<std::string>& method_paths);

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Histogram>& rpc_duration_;
  prometheus::Family<prometheus::Counter>& rpc_errors_;
  prometheus::Family<prometheus::Gauge>& active_streams_;
  prometheus::Counter& frames_ingested_;
  prometheus::Counter& ingested_bytes_;
  prometheus::Family<prometheus::Histogram>& model_inference_;
  prometheus::Family<prometheus::Counter>& masks_stored_;
  prometheus::Histogram& selection_seconds_;
  prometheus::Counter& frames_picked_;
  prometheus::Family<prometheus::Counter>& propagated_frames_;
  prometheus::Family<prometheus::Histogram>& propagation_frame_seconds_;
  prometheus::Histogram& live_latency_;
  prometheus::Counter& live_frames_;
  prometheus::Family<prometheus::Gauge>& queue_depth_;
  prometheus::Family<prometheus::Counter>& auth_rejections_;
};

// "/<service>/<Method>" for each method of `service_full_name` in the
// generated descriptor pool (e.g. "transeg.v1.LabellingService": its
// messages are linked wherever the service is). Errors: NOT_FOUND when the
// pool does not have it (gRPC's own health service, for one, is served
// without linking health.pb.cc into the binary).
absl::StatusOr<std::vector<std::string>> MethodPaths(
    const std::string& service_full_name);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_OPS_TELEMETRY_H_
