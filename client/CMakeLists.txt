# The `transeg` CLI. Talks to servers only through the generated stubs; the
# embedded mode links the server library to start one in-process.
transeg_cc_library(NAME transeg_client_lib
  SRCS
    annotation_formats.cc
    client.cc
    command_line.cc
    command_support.cc
    connection.cc
    embedded_server.cc
    file_tree.cc
    frame_source.cc
    live_window.cc
    progress_bar.cc
    training_export.cc
    uploader.cc
  DEPS transeg_proto transeg_grpc_status transeg_server_lib transeg_core_data transeg_core_io
       transeg_core_util absl::statusor absl::strings absl::time gRPC::grpc++ opencv_core
       opencv_imgcodecs opencv_imgproc opencv_videoio nlohmann_json::nlohmann_json)

# The HTML report of `transeg demo`.
transeg_cc_library(NAME transeg_client_demo_report
  SRCS demo_report.cc
  DEPS transeg_proto transeg_core_data transeg_core_eval transeg_core_io
       transeg_core_util absl::status absl::strings opencv_core opencv_imgproc)

transeg_cc_binary(NAME transeg
  SRCS main.cc demo_command.cc export_command.cc models_command.cc features_command.cc attention_command.cc live_command.cc picks_command.cc propagate_command.cc push_masks_command.cc score_command.cc select_command.cc sequence_commands.cc
  DEPS transeg_client_lib transeg_client_demo_report transeg_core_data transeg_core_eval transeg_core_features transeg_core_propagation transeg_core_selection transeg_core_vit absl::strings
       nlohmann_json::nlohmann_json)
