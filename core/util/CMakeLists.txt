transeg_cc_library(NAME transeg_core_util
  DEPS absl::status absl::statusor absl::strings)
