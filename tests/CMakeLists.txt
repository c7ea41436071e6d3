# Tests mirror the source tree. Labels: unit, integration, e2e.
add_library(transeg_testing STATIC testing/sample_data.cc testing/test_images.cc)
target_include_directories(transeg_testing PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(transeg_testing PUBLIC transeg_core_util GTest::gtest
  PRIVATE opencv_core opencv_imgcodecs)
# A real S3-compatible server (OpenStack Swift) for the object-store tests.
transeg_cc_library(NAME transeg_testing_swift
  SRCS testing/swift_server.cc
  DEPS absl::status absl::statusor GTest::gtest
  PRIVATE_DEPS transeg_core_util absl::strings CURL::libcurl)
# A real PostgreSQL server per test binary (initdb + postgres in a temp dir).
add_library(transeg_testing_postgres STATIC testing/postgres_server.cc)
target_include_directories(transeg_testing_postgres PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(transeg_testing_postgres PUBLIC GTest::gtest absl::status
  absl::statusor PRIVATE PostgreSQL::PostgreSQL absl::strings absl::str_format)

add_subdirectory(core)

if(TRANSEG_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(e2e)
add_subdirectory(deploy)
add_subdirectory(fuzz)
add_subdirectory(crash)

# The layering rule, checked textually as a second guard beside the link
# graph: core/ never includes gRPC or protobuf headers.
add_test(NAME core_has_no_grpc_or_protobuf
  COMMAND sh -c "! grep -rEn '#include [\"<](grpc|google/protobuf)|[.]pb[.]h' core"
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(core_has_no_grpc_or_protobuf PROPERTIES LABELS unit)
