transeg_cc_library(NAME transeg_core_selection
  SRCS
    fps.cc
    sequence_selection.cc
  DEPS transeg_core_nn transeg_core_util absl::status absl::statusor absl::strings
       absl::span Threads::Threads)
