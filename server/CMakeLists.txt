# The gRPC edge, one target per room (docs/architecture.md), each linking
# only the rooms below it:
#   transeg-server -> transeg_server (assembly; store_config: which Store and
#   JobBoard) -> rpc
#   rpc -> worker_stream -> ops;  rpc -> jobs -> models;  rpc -> job_runner;
#   rpc -> ops
# rpc: the two services, one reactor per streaming RPC, proto <-> core, the
# stream templates (worker_stream, stored_stream, ingest_stream,
# job_stream_reactor) and the jobs Propagate and SelectFrames run
# (propagation_job, selection_job); jobs: store + core work with no
# streaming and no protobuf, and the JobRunner; models: the model directory
# and the served catalog; ops: auth, call caps, telemetry, /metrics,
# signals. absl::Status <-> grpc::Status is proto/grpc_status, shared with
# client/.
add_subdirectory(ops)
add_subdirectory(models)
add_subdirectory(jobs)
add_subdirectory(rpc)

transeg_cc_library(NAME transeg_server
  SRCS server.cc store_config.cc
  DEPS transeg_server_rpc transeg_server_job_runner transeg_server_models transeg_server_ops transeg_proto
       transeg_core_store transeg_core_store_postgres transeg_core_store_s3 transeg_core_io transeg_core_util
       absl::statusor absl::time absl::synchronization absl::strings
       gRPC::grpc++ gRPC::grpc++_reflection)

transeg_cc_binary(NAME transeg-server
  SRCS main.cc
  DEPS transeg_server transeg_server_ops absl::flags absl::flags_parse absl::flags_usage
       absl::strings)

# The container HEALTHCHECK's grpc.health.v1 client: the proto library only,
# so the runtime image needs no extra packages for it.
transeg_cc_binary(NAME transeg-health
  SRCS health_probe.cc
  DEPS transeg_proto absl::flags absl::flags_parse absl::flags_usage absl::time gRPC::grpc++)
