transeg_cc_library(NAME transeg_core_eval
  SRCS
    confusion_matrix.cc
    davis.cc
    pictures.cc
    score.cc
  DEPS transeg_core_data transeg_core_io transeg_core_util opencv_core opencv_imgproc opencv_imgcodecs
       absl::status absl::statusor absl::strings absl::str_format Threads::Threads
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
