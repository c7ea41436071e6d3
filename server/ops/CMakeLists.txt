# Running the server: transport security and tokens (auth), caps on calls
# (call_limit), Prometheus families and the RPC interceptor (telemetry), the
# /metrics endpoint (metrics_http_server), process signals (signal_watcher).
transeg_cc_library(NAME transeg_server_ops
  SRCS auth.cc call_limit.cc metrics_http_server.cc signal_watcher.cc telemetry.cc
  DEPS transeg_core_io transeg_core_util absl::status absl::statusor absl::strings
       absl::synchronization absl::time gRPC::grpc++ protobuf::libprotobuf
       prometheus-cpp::core
  PRIVATE_DEPS nlohmann_json::nlohmann_json OpenSSL::Crypto)
