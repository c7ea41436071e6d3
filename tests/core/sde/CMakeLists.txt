transeg_cc_test(NAME sde_depth_network_test SRCS depth_network_test.cc
  DEPS transeg_core_sde transeg_core_io)
