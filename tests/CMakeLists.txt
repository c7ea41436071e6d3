# Tests mirror the source tree. Labels: unit, integration, e2e.
add_library(transeg_testing STATIC testing/sample_data.cc)
target_include_directories(transeg_testing PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(transeg_testing PUBLIC GTest::gtest)

add_subdirectory(core)
