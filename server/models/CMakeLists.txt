# Served models: the model directory's layout, loading and self-checks
# (model_directory), and the snapshot each request takes, swapped by hot
# reloads (model_catalog).
transeg_cc_library(NAME transeg_server_models
  SRCS model_catalog.cc model_directory.cc
  DEPS transeg_core_vit transeg_core_sde transeg_core_features transeg_core_io
       transeg_core_util opencv_core absl::statusor absl::strings absl::synchronization
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
