# Talking to a server: the stubs' wrapper (deadlines, StatusOr), the
# embedded in-process server, the resumable uploader, the live window.
transeg_cc_library(NAME transeg_client_rpc
  SRCS client.cc embedded_server.cc live_window.cc uploader.cc
  DEPS transeg_proto transeg_grpc_status transeg_server transeg_server_ops transeg_client_io
       transeg_core_io transeg_core_util absl::statusor absl::strings absl::synchronization
       absl::time gRPC::grpc++)
