transeg_cc_library(NAME transeg_core_nn
  SRCS
    attention.cc
    gelu.cc
    layer_norm.cc
    linear.cc
    parallel.cc
    resize.cc
  DEPS Eigen3::Eigen Threads::Threads)
# GCC 12 reports Eigen's AVX-512 packet code (_mm512_undefined_ps operands of
# masked min/max/unpack) as maybe-uninitialized: a known false positive.
# PUBLIC: every target that links core/nn instantiates the same Eigen code.
target_compile_options(transeg_core_nn PUBLIC -Wno-maybe-uninitialized)
