find_package(PNG REQUIRED)

transeg_cc_library(NAME transeg_core_data
  SRCS
    label_png.cc
    datasets.cc
    ontology.cc
    synthetic.cc
  DEPS transeg_core_io transeg_core_util opencv_core opencv_imgproc opencv_imgcodecs
       absl::status absl::statusor absl::strings absl::str_format
  PRIVATE_DEPS PNG::PNG nlohmann_json::nlohmann_json)
