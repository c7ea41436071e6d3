transeg_cc_test(NAME vit_config_test SRCS vit_config_test.cc DEPS transeg_core_vit)
transeg_cc_test(NAME vit_weights_test SRCS vit_weights_test.cc DEPS transeg_core_vit transeg_core_io)
transeg_cc_test(NAME vit_preprocess_test SRCS preprocess_test.cc DEPS transeg_core_vit)
transeg_cc_test(NAME vit_model_test SRCS vit_model_test.cc DEPS transeg_core_vit transeg_core_io
  TIMEOUT 600)
transeg_cc_test(NAME vit_features_export_test SRCS features_export_test.cc
  DEPS transeg_core_vit transeg_core_io)
transeg_cc_test(NAME vit_dinov2_model_test SRCS dinov2_model_test.cc
  DEPS transeg_core_vit transeg_core_io TIMEOUT 600)
transeg_cc_test(NAME vit_attention_maps_test SRCS attention_maps_test.cc
  DEPS transeg_core_vit transeg_core_io opencv_imgcodecs)
