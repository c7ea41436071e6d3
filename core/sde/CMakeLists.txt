transeg_cc_library(NAME transeg_core_sde SRCS depth_network.cc DEPS
                       transeg_core_util opencv_core opencv_imgproc opencv_dnn
                           absl::status absl::statusor absl::strings
                               PRIVATE_DEPS nlohmann_json::nlohmann_json)
