transeg_cc_test(NAME status_macros_test SRCS status_macros_test.cc DEPS transeg_core_util)
transeg_cc_test(NAME sha256_test SRCS sha256_test.cc DEPS transeg_core_util)
