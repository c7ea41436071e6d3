transeg_cc_test(NAME label_propagation_test SRCS label_propagation_test.cc
  DEPS transeg_core_propagation)
