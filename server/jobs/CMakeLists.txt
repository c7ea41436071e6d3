# Store + core work behind the RPCs that stream nothing of their own: frame
# selection over stored sequences.
transeg_cc_library(NAME transeg_server_jobs
  SRCS frame_selection.cc
  DEPS transeg_proto transeg_server_models transeg_core_selection transeg_core_store
       transeg_core_features transeg_core_data transeg_core_io transeg_core_util
       opencv_core absl::statusor absl::strings)
