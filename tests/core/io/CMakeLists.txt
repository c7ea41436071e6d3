transeg_cc_test(NAME image_test SRCS image_test.cc DEPS transeg_core_io)
transeg_cc_test(NAME npy_test SRCS npy_test.cc DEPS transeg_core_io)
transeg_cc_test(NAME safetensors_test SRCS safetensors_test.cc DEPS transeg_core_io)
transeg_cc_test(NAME torch_checkpoint_test SRCS torch_checkpoint_test.cc DEPS transeg_core_io)
