# Fuzz targets for the decoders and request validators (docs/reliability.md).
# Each fuzz_<x>.cc is linked twice:
#   fuzz_<x>_replay (every build, any compiler): the target plus replay_main.cc;
#     the ctest fuzz_<x>_corpus replays corpus/<x>/ (seeds and every input
#     that ever crashed), so a fixed crash stays fixed.
#   fuzz_<x> (only with -DTRANSEG_FUZZ=ON and clang): linked with libFuzzer;
#     tests/fuzz/run_fuzzers.sh configures that build and runs each target.
option(TRANSEG_FUZZ "Build the libFuzzer targets (clang only; see tests/fuzz/run_fuzzers.sh)" OFF)

add_library(transeg_fuzz_target STATIC fuzz_target.cc)
target_include_directories(transeg_fuzz_target PUBLIC "${PROJECT_SOURCE_DIR}")

# transeg_fuzz_target(<x> [SRCS extra.cc ...] DEPS target ...)
function(transeg_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "SRCS;DEPS" ${ARGN})
  transeg_cc_binary(NAME fuzz_${name}_replay
    SRCS fuzz_${name}.cc replay_main.cc ${ARG_SRCS}
    DEPS transeg_fuzz_target ${ARG_DEPS})
  add_test(NAME fuzz_${name}_corpus
    COMMAND fuzz_${name}_replay "${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}"
    WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
  transeg_test_timeout(timeout 120)
  set_tests_properties(fuzz_${name}_corpus PROPERTIES LABELS unit TIMEOUT ${timeout})
  if(TRANSEG_FUZZ)
    transeg_cc_binary(NAME fuzz_${name} SRCS fuzz_${name}.cc ${ARG_SRCS}
      DEPS transeg_fuzz_target ${ARG_DEPS})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endif()
endfunction()

transeg_fuzz_target(npy DEPS transeg_core_io)
transeg_fuzz_target(safetensors DEPS transeg_core_io)
transeg_fuzz_target(torch_checkpoint DEPS transeg_core_io)
transeg_fuzz_target(pickle DEPS transeg_core_io)
transeg_fuzz_target(image DEPS transeg_core_io)
transeg_fuzz_target(label_map DEPS transeg_core_data)
# ToLabelIds is compiled in from its source rather than linked from
# transeg_server, so the fuzz build need not build the whole server.
transeg_fuzz_target(mask_request
  SRCS "${PROJECT_SOURCE_DIR}/server/rpc/proto_convert.cc"
  DEPS transeg_proto transeg_server_jobs transeg_core_data opencv_core)
