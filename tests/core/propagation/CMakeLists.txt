transeg_cc_test(NAME label_propagation_test SRCS label_propagation_test.cc
  DEPS transeg_core_propagation)
transeg_cc_test(NAME label_propagator_test SRCS label_propagator_test.cc
  DEPS transeg_core_propagation)
transeg_cc_test(NAME propagate_folder_test SRCS propagate_folder_test.cc
  DEPS transeg_core_propagation transeg_core_eval absl::str_format)
transeg_cc_test(NAME propagation_pytorch_golden_test SRCS pytorch_golden_test.cc
  DEPS transeg_core_propagation transeg_core_io)
transeg_cc_test(NAME propagate_sequence_test SRCS propagate_sequence_test.cc
  DEPS transeg_core_propagation)
transeg_cc_test(NAME flow_guided_pass_test SRCS flow_guided_pass_test.cc
  DEPS transeg_core_propagation)
