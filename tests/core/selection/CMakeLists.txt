transeg_cc_test(NAME selection_fps_test SRCS fps_test.cc DEPS transeg_core_selection)
transeg_cc_test(NAME selection_sequence_test SRCS sequence_selection_test.cc
  DEPS transeg_core_selection)
transeg_cc_test(NAME selection_descriptors_test SRCS descriptors_test.cc
  DEPS transeg_core_selection transeg_core_data)
transeg_cc_test(NAME selection_students_test SRCS students_test.cc
  DEPS transeg_core_selection)
transeg_cc_test(NAME selection_select_command_test SRCS select_command_test.cc
  DEPS transeg_core_selection transeg_core_data nlohmann_json::nlohmann_json)
