transeg_cc_library(NAME transeg_core_io
  SRCS
    image.cc
  DEPS transeg_core_util opencv_core opencv_imgcodecs opencv_imgproc absl::status absl::statusor absl::strings)
