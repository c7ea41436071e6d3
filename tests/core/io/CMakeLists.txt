transeg_cc_test(NAME image_test SRCS image_test.cc DEPS transeg_core_io)
