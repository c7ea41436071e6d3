# The gRPC edge: thin services translating proto <-> core, health,
# reflection, metrics. Status mapping lives only in grpc_status.
transeg_cc_library(NAME transeg_grpc_status
  SRCS grpc_status.cc
  DEPS absl::status gRPC::grpc++)

transeg_cc_library(NAME transeg_server_lib
  SRCS
    auth.cc
    call_limit.cc
    signal_watcher.cc
    frame_selection.cc
    get_frames_reactor.cc
    get_segmentation_reactor.cc
    labelling_service.cc
    model_catalog.cc
    model_registry.cc
    propagate_reactor.cc
    proto_convert.cc
    segment_live_reactor.cc
    segmentation_service.cc
    select_frames_reactor.cc
    server.cc
    telemetry.cc
    submit_masks_reactor.cc
    upload_sequence_reactor.cc
  DEPS transeg_proto transeg_grpc_status transeg_core_store transeg_core_data transeg_core_util
       transeg_core_eval transeg_core_features transeg_core_vit transeg_core_io
       transeg_core_selection
       transeg_core_propagation
       opencv_core opencv_imgproc
       absl::statusor absl::time absl::synchronization absl::strings
       gRPC::grpc++ gRPC::grpc++_reflection prometheus-cpp::core prometheus-cpp::pull
  PRIVATE_DEPS nlohmann_json::nlohmann_json OpenSSL::Crypto)

transeg_cc_binary(NAME transeg-server
  SRCS main.cc
  DEPS transeg_server_lib absl::flags absl::flags_parse absl::flags_usage absl::strings)

# The container HEALTHCHECK's grpc.health.v1 client: the proto library only,
# so the runtime image needs no extra packages for it.
transeg_cc_binary(NAME transeg-health
  SRCS health_probe.cc
  DEPS transeg_proto absl::flags absl::flags_parse absl::flags_usage absl::time gRPC::grpc++)
