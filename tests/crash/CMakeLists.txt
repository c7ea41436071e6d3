# Crash safety and full-disk tests (docs/reliability.md).
# crash_test drives real transeg-server and transeg processes from this
# build tree, SIGKILLing the server at random points.
transeg_cc_test(NAME crash_test SRCS crash_test.cc child_process.cc
  DEPS transeg_client_commands transeg_core_store transeg_core_io transeg_core_util
       absl::strings absl::str_format absl::time gRPC::grpc++
  LABELS integration TIMEOUT 240)
target_compile_definitions(crash_test PRIVATE
  TRANSEG_SERVER_BINARY="$<TARGET_FILE:transeg-server>"
  TRANSEG_CLI_BINARY="$<TARGET_FILE:transeg>")
add_dependencies(crash_test transeg-server transeg)

# The data directory on a 2 MiB tmpfs (skips without CAP_SYS_ADMIN).
transeg_cc_test(NAME full_disk_test SRCS full_disk_test.cc
  DEPS transeg_server transeg_client_commands transeg_core_store transeg_core_io
       SQLite::SQLite3
  LABELS integration TIMEOUT 120)

# SIGTERM drains transeg-server and /metrics serves in three machine states
# (a library like OpenBLAS-pthread preloaded, the system BLAS, the reference
# BLAS).
add_library(openblas_like SHARED openblas_like.cc)
target_link_libraries(openblas_like PRIVATE Threads::Threads)
transeg_cc_test(NAME shutdown_drain_test SRCS shutdown_drain_test.cc child_process.cc
  DEPS transeg_client_commands transeg_server_test_fixture transeg_proto transeg_core_io transeg_core_util
       absl::strings absl::str_format absl::time gRPC::grpc++
  LABELS integration TIMEOUT 240)
target_compile_definitions(shutdown_drain_test PRIVATE
  TRANSEG_SERVER_BINARY="$<TARGET_FILE:transeg-server>"
  TRANSEG_OPENBLAS_LIKE_LIBRARY="$<TARGET_FILE:openblas_like>")
add_dependencies(shutdown_drain_test transeg-server openblas_like)

# Replicas over one real PostgreSQL and one real S3-compatible bucket
# (Swift): shared state, resumed uploads, job takeover, following a job on
# another replica, PostgreSQL and object store faults, --migrate_store.
transeg_cc_test(NAME replicas_test SRCS replicas_test.cc child_process.cc
  DEPS transeg_client_commands transeg_server_test_fixture transeg_proto
       transeg_core_store_postgres transeg_core_store_s3 transeg_testing_postgres
       transeg_testing_swift transeg_core_io transeg_core_util
       absl::strings absl::str_format absl::time gRPC::grpc++
  LABELS integration TIMEOUT 300)
target_compile_definitions(replicas_test PRIVATE
  TRANSEG_SERVER_BINARY="$<TARGET_FILE:transeg-server>")
add_dependencies(replicas_test transeg-server)
