transeg_cc_test(NAME command_line_test SRCS command_line_test.cc DEPS transeg_client_commands)
transeg_cc_test(NAME annotation_formats_test SRCS annotation_formats_test.cc
  DEPS transeg_client_io transeg_core_data opencv_core opencv_imgcodecs)
transeg_cc_test(NAME frame_source_test SRCS frame_source_test.cc
  DEPS transeg_client_io opencv_core opencv_imgcodecs opencv_videoio)
transeg_cc_test(NAME demo_report_test SRCS demo_report_test.cc
  DEPS transeg_client_io opencv_core opencv_imgcodecs)
# `transeg demo` end to end, embedded (RunDemo).
transeg_cc_test(NAME demo_command_test SRCS demo_command_test.cc
  DEPS transeg_client_commands transeg_server transeg_core_store
       transeg_core_vit transeg_core_io
  LABELS integration)
transeg_cc_test(NAME connection_test SRCS connection_test.cc DEPS transeg_client_commands transeg_server LABELS integration)
# The library and the `transeg export` command.
transeg_cc_test(NAME training_export_test
  SRCS training_export_test.cc
  DEPS transeg_client_commands transeg_core_io LABELS integration)
# The picks / push-masks commands (transeg_client_commands).
transeg_cc_test(NAME picks_command_test
  SRCS picks_command_test.cc
  DEPS transeg_client_commands transeg_server transeg_core_data transeg_core_store
       transeg_core_io nlohmann_json::nlohmann_json
  LABELS integration)
transeg_cc_test(NAME live_window_test SRCS live_window_test.cc DEPS transeg_client_rpc)
# docs/training.md's trainer commands against monodepth2's argument list
# (tests/testdata/monodepth2) and the export's constants; no torch needed.
add_test(NAME trainer_commands_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/trainer_commands_test.py
          --repo ${PROJECT_SOURCE_DIR}
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(trainer_commands_test PROPERTIES LABELS unit TIMEOUT 60)
# The bodies of the commands that run on local files (client/commands/local_*).
transeg_cc_test(NAME local_selection_test SRCS local_selection_test.cc
  DEPS transeg_client_commands transeg_core_selection transeg_core_data transeg_core_io
       nlohmann_json::nlohmann_json opencv_imgcodecs)
transeg_cc_test(NAME local_propagation_test SRCS local_propagation_test.cc
  DEPS transeg_client_commands transeg_core_propagation transeg_core_features
       transeg_core_data transeg_core_eval absl::str_format opencv_imgcodecs)
transeg_cc_test(NAME local_vit_test SRCS local_vit_test.cc
  DEPS transeg_client_commands transeg_core_vit transeg_core_io opencv_imgcodecs)
