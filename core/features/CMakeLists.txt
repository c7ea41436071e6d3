transeg_cc_library(NAME transeg_core_features
  SRCS
    builtin_feature_extractor.cc
    feature_extractor.cc
    vit_feature_extractor.cc
  DEPS transeg_core_vit transeg_core_nn transeg_core_util opencv_core opencv_imgproc
       absl::status absl::statusor absl::strings)
