# Helpers that give every transeg target the same flags (leveldb / abseil
# pattern): transeg_cc_library, transeg_cc_binary, transeg_cc_test.

set(TRANSEG_WARNINGS -Wall -Wextra)
if(TRANSEG_WERROR)
  list(APPEND TRANSEG_WARNINGS -Werror)
endif()
set(TRANSEG_OPT_FLAGS "")
if(TRANSEG_NATIVE)
  list(APPEND TRANSEG_OPT_FLAGS -march=native)
endif()

function(_transeg_target_flags target)
  target_compile_options(${target} PRIVATE ${TRANSEG_WARNINGS} ${TRANSEG_OPT_FLAGS})
  target_include_directories(${target} PUBLIC "${PROJECT_SOURCE_DIR}")
endfunction()

# transeg_cc_library(NAME name SRCS a.cc ... [DEPS target ...] [PRIVATE_DEPS ...])
# A header-only library passes no SRCS and becomes an INTERFACE target.
function(transeg_cc_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS;PRIVATE_DEPS" ${ARGN})
  if(ARG_SRCS)
    add_library(${ARG_NAME} STATIC ${ARG_SRCS})
    _transeg_target_flags(${ARG_NAME})
    target_link_libraries(${ARG_NAME} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  else()
    add_library(${ARG_NAME} INTERFACE)
    target_include_directories(${ARG_NAME} INTERFACE "${PROJECT_SOURCE_DIR}")
    target_link_libraries(${ARG_NAME} INTERFACE ${ARG_DEPS})
  endif()
endfunction()

# transeg_cc_binary(NAME name SRCS a.cc ... [DEPS target ...])
function(transeg_cc_binary)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  _transeg_target_flags(${ARG_NAME})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS})
endfunction()

# transeg_test_timeout(OUT seconds): sets OUT to the TIMEOUT a test that needs
# `seconds` in Release gets in this build type: four times as much in Asan,
# where sanitized code runs several times slower (live_service_test: 158 s
# on a quiet machine, over 300 s beside other builds).
function(transeg_test_timeout out seconds)
  if(CMAKE_BUILD_TYPE STREQUAL "Asan")
    math(EXPR seconds "${seconds} * 4")
  endif()
  set(${out} ${seconds} PARENT_SCOPE)
endfunction()

# transeg_cc_test(NAME name SRCS a_test.cc ... [DEPS ...] [LABELS unit|integration|e2e]
#                 [TIMEOUT seconds])
# Links GoogleTest's main and registers every TEST with ctest (gtest_discover_tests
# is avoided: one ctest entry per binary keeps the 2-core CI fast).
function(transeg_cc_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;DEPS;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  _transeg_target_flags(${ARG_NAME})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} transeg_testing GTest::gmock GTest::gtest_main)
  add_test(NAME ${ARG_NAME} COMMAND ${ARG_NAME} WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  transeg_test_timeout(ARG_TIMEOUT ${ARG_TIMEOUT})
  set_tests_properties(${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "TRANSEG_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
