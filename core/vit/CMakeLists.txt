transeg_cc_library(NAME transeg_core_vit
  SRCS
    attention_maps.cc
    features_export.cc
    preprocess.cc
    vit_config.cc
    vit_model.cc
    vit_weights.cc
  DEPS transeg_core_nn transeg_core_io transeg_core_util opencv_core opencv_imgproc
       absl::status absl::statusor absl::strings absl::str_format)
