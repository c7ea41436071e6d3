# Google Benchmark programs (timing lives here, never in unit tests).
transeg_cc_binary(NAME vit_bench SRCS vit_bench.cc
  DEPS transeg_core_vit transeg_core_nn benchmark::benchmark)
transeg_cc_binary(NAME weights_read_bench SRCS weights_read_bench.cc
  DEPS transeg_core_io benchmark::benchmark)
transeg_cc_binary(NAME eval_bench SRCS eval_bench.cc
  DEPS transeg_core_eval transeg_core_data benchmark::benchmark)
transeg_cc_binary(NAME propagation_bench SRCS propagation_bench.cc
  DEPS transeg_client_commands transeg_core_propagation transeg_core_eval
       benchmark::benchmark)
transeg_cc_binary(NAME selection_bench SRCS selection_bench.cc
  DEPS transeg_core_selection transeg_core_features transeg_core_propagation
       transeg_core_eval transeg_core_data benchmark::benchmark)
# Store operations on SQLite, PostgreSQL + files and PostgreSQL + S3 (real
# PostgreSQL and Swift servers, started by the program; issue 16).
transeg_cc_binary(NAME store_bench SRCS store_bench.cc
  DEPS transeg_core_store transeg_core_store_postgres transeg_core_store_s3
       transeg_testing transeg_testing_postgres transeg_testing_swift
       transeg_core_io transeg_core_util opencv_core opencv_imgcodecs absl::strings
       benchmark::benchmark)
transeg_cc_binary(NAME live_bench SRCS live_bench.cc
  DEPS transeg_server transeg_core_propagation transeg_core_features transeg_core_data
       transeg_core_io transeg_core_vit transeg_core_util opencv_imgcodecs opencv_imgproc
       benchmark::benchmark)
# Load test (issue 8): robots against a transeg-server child process; a plain
# program. The ctest entry is its --quick smoke run (~10 s).
transeg_cc_binary(NAME load_bench SRCS load_bench.cc
  DEPS transeg_client_commands transeg_core_util absl::flags absl::flags_parse
       absl::flags_usage absl::strings)
target_compile_definitions(load_bench PRIVATE
  TRANSEG_SERVER_BINARY="$<TARGET_FILE:transeg-server>")
add_dependencies(load_bench transeg-server)
add_test(NAME load_bench_quick COMMAND load_bench --quick
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(load_bench_quick PROPERTIES LABELS integration TIMEOUT 120
  SKIP_RETURN_CODE 77)
# Issue 19's quality table (propagation methods x keyframe strategies on the
# sample clips); a plain program.
transeg_cc_binary(NAME quality_bench SRCS quality_bench.cc
  DEPS transeg_core_selection transeg_core_propagation transeg_core_features
       transeg_core_eval transeg_core_data transeg_core_io opencv_imgcodecs
       absl::strings)
# Issue 16: 16 robots uploading across 3 replicas against 1, and Propagate
# jobs spread over replicas (transeg-server processes over real PostgreSQL
# and Swift servers, started by the program); a Google Benchmark with
# manual timing, not a ctest test.
transeg_cc_binary(NAME replicas_bench
  SRCS replicas_bench.cc ${PROJECT_SOURCE_DIR}/tests/crash/child_process.cc
  DEPS transeg_client_rpc transeg_proto transeg_core_store transeg_core_store_postgres
       transeg_core_store_s3 transeg_testing transeg_testing_postgres
       transeg_testing_swift transeg_core_io transeg_core_util absl::strings
       absl::str_format absl::time gRPC::grpc++ benchmark::benchmark)
target_compile_definitions(replicas_bench PRIVATE
  TRANSEG_SERVER_BINARY="$<TARGET_FILE:transeg-server>")
add_dependencies(replicas_bench transeg-server)
