// File: server/telemetry.h
//
// Prometheus metrics of the server. Names follow the Prometheus conventions:
// the transeg_ prefix, base units, _total on counters, _seconds histograms,
// and no per-sequence or per-frame labels (unbounded cardinality).
// docs/metrics.md lists every family.
#ifndef TRANSEG_SERVER_TELEMETRY_H_
#define TRANSEG_SERVER_TELEMETRY_H_

#include <memory>
#include <string>

#include "grpcpp/support/server_interceptor.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"

namespace transeg::server {

class ServerMetrics {
 public:
  ServerMetrics();
  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // Shared with the HTTP exposer, which serialises it on each scrape.
  std::shared_ptr<prometheus::Registry> registry() const { return registry_; }

  // Records one finished RPC. `full_method` is gRPC's
  // "/package.Service/Method". Thread-safe.
  void ObserveRpc(const char* full_method, grpc::StatusCode code,
                  double seconds);

  // Counts a frame newly stored by an upload. Thread-safe.
  void AddIngestedFrame(int64_t encoded_bytes);

  // Records one forward pass of `model` (a name from the model registry,
  // so the label set is bounded). Thread-safe.
  void ObserveInference(const std::string& model, double seconds);

  // A factory for the interceptor that times every RPC; ObserveRpc is called
  // when the server sends the call's status. `this` must outlive the server.
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
  NewRpcInterceptorFactory();

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Histogram>& rpc_duration_;
  prometheus::Counter& frames_ingested_;
  prometheus::Counter& ingested_bytes_;
  prometheus::Family<prometheus::Histogram>& model_inference_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_TELEMETRY_H_
