transeg_cc_library(NAME transeg_core_util
  SRCS sha256.cc temp_dir.cc
  DEPS absl::status absl::statusor absl::strings
  PRIVATE_DEPS OpenSSL::Crypto)
