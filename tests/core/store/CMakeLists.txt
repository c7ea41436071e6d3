transeg_cc_test(NAME file_blob_store_test SRCS file_blob_store_test.cc DEPS transeg_core_store)
# Against a real Swift started by the test (tests/testing/swift_server.h);
# skips, naming the package, where Swift is not installed.
transeg_cc_test(NAME s3_blob_store_test SRCS s3_blob_store_test.cc
  DEPS transeg_core_store_s3 transeg_testing_swift CURL::libcurl
  LABELS integration TIMEOUT 120)
transeg_cc_test(NAME sqlite_store_test SRCS sqlite_store_test.cc
  DEPS transeg_core_store opencv_core opencv_imgcodecs SQLite::SQLite3)
transeg_cc_test(NAME sqlite_statement_test SRCS sqlite_statement_test.cc
  DEPS transeg_core_store SQLite::SQLite3)
transeg_cc_test(NAME sqlite_schema_test SRCS sqlite_schema_test.cc
  DEPS transeg_core_store SQLite::SQLite3)
# The JobBoard contract over the memory and PostgreSQL boards.
transeg_cc_test(NAME job_board_test SRCS job_board_test.cc
  DEPS transeg_core_store transeg_core_store_postgres transeg_testing_postgres
       absl::time
  LABELS integration)
transeg_cc_test(NAME store_location_test SRCS store_location_test.cc DEPS transeg_core_store)
transeg_cc_test(NAME store_copy_test SRCS store_copy_test.cc DEPS transeg_core_store opencv_core)
transeg_cc_test(NAME upload_checks_test SRCS upload_checks_test.cc
  DEPS transeg_core_store)

# The Store back ends that store_backends.h makes, each "name:label". Every
# backend-parameterized test binary gets one ctest entry per back end,
# <binary>_<name>, running that back end's instances only (gtest filter
# */<name>); the PostgreSQL ones are integration tests (each binary starts
# one PostgreSQL server). A new back end adds its entry here and in
# AllStoreBackends(); StoreBackendsTest checks that both lists agree.
set(TRANSEG_STORE_BACKENDS sqlite:unit postgres_files:integration
  postgres_s3:integration)

# transeg_store_backend_test(NAME name SRCS a_test.cc ... [DEPS ...] [TIMEOUT s])
function(transeg_store_backend_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;DEPS" ${ARGN})
  transeg_cc_binary(NAME ${ARG_NAME} SRCS ${ARG_SRCS} store_backends.cc
    DEPS ${ARG_DEPS} transeg_core_store transeg_core_store_postgres
         transeg_core_store_s3 transeg_testing transeg_testing_postgres
         transeg_testing_swift absl::strings
         GTest::gmock GTest::gtest_main)
  set(names "")
  foreach(backend ${TRANSEG_STORE_BACKENDS})
    string(REPLACE ":" ";" parts "${backend}")
    list(GET parts 0 name)
    list(GET parts 1 label)
    # The plain TESTs (StoreBackendsTest) run with the first back end.
    if(names)
      set(filter "*/${name}")
    else()
      set(filter "*/${name}:StoreBackendsTest.*")
    endif()
    list(APPEND names ${name})
    add_test(NAME ${ARG_NAME}_${name} COMMAND ${ARG_NAME} --gtest_filter=${filter}
      WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
    if(ARG_TIMEOUT)
      transeg_test_timeout(timeout ${ARG_TIMEOUT})
    else()
      transeg_test_timeout(timeout 300)
    endif()
    set_tests_properties(${ARG_NAME}_${name} PROPERTIES LABELS ${label}
      TIMEOUT ${timeout} ENVIRONMENT "TRANSEG_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  endforeach()
  string(REPLACE ";" "," names "${names}")
  target_compile_definitions(${ARG_NAME} PRIVATE TRANSEG_STORE_BACKENDS="${names}")
endfunction()

transeg_store_backend_test(NAME store_conformance_test SRCS store_conformance_test.cc
  DEPS opencv_core opencv_imgcodecs)
transeg_store_backend_test(NAME store_crash_test SRCS store_crash_test.cc
  DEPS opencv_core opencv_imgcodecs TIMEOUT 600)

# The PostgreSQL store's own tests, each binary with one real server.
transeg_cc_test(NAME postgres_connection_test SRCS postgres_connection_test.cc
  DEPS transeg_core_store_postgres transeg_testing_postgres absl::strings
  LABELS integration)
transeg_cc_test(NAME postgres_store_test SRCS postgres_store_test.cc
  DEPS transeg_core_store_postgres transeg_testing_postgres absl::strings
       absl::str_format opencv_core opencv_imgcodecs
  LABELS integration)
