transeg_cc_library(NAME transeg_core_propagation
  SRCS
    flow_guided_pass.cc
    label_propagator.cc
    propagation_kernel.cc
    sequence_propagation.cc
  DEPS transeg_core_features transeg_core_data transeg_core_vit transeg_core_nn
       transeg_core_io transeg_core_util opencv_core opencv_imgproc opencv_video
       absl::status absl::statusor absl::strings)
