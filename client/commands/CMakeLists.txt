# One file per command (docs/cli.md), the command line and its flags, how a
# command reaches a server (connection); the bodies of the commands that run
# on local files (local_selection, local_propagation, local_vit: core
# library calls in the CLI's layout) and of `export` (training_export).
transeg_cc_library(NAME transeg_client_commands
  SRCS
    command_line.cc
    command_support.cc
    connection.cc
    demo_command.cc
    attention_command.cc
    export_command.cc
    features_command.cc
    live_command.cc
    local_propagation.cc
    local_selection.cc
    local_vit.cc
    models_command.cc
    picks_command.cc
    propagate_command.cc
    push_masks_command.cc
    score_command.cc
    select_command.cc
    sequence_commands.cc
    training_export.cc
  DEPS transeg_client_rpc transeg_client_io transeg_proto transeg_core_data transeg_core_eval
       transeg_core_features transeg_core_propagation transeg_core_sde transeg_core_selection
       transeg_core_vit
       transeg_core_io transeg_core_util absl::statusor absl::strings absl::str_format
       absl::synchronization gRPC::grpc++ protobuf::libprotobuf opencv_core opencv_imgcodecs
       opencv_imgproc opencv_videoio nlohmann_json::nlohmann_json)
