transeg_cc_test(NAME file_blob_store_test SRCS file_blob_store_test.cc DEPS transeg_core_store)
# Against a real Swift started by the test (tests/testing/swift_server.h);
# skips, naming the package, where Swift is not installed.
transeg_cc_test(NAME s3_blob_store_test SRCS s3_blob_store_test.cc
  DEPS transeg_core_store_s3 transeg_testing_swift CURL::libcurl
  LABELS integration TIMEOUT 120)
transeg_cc_test(NAME sqlite_store_test SRCS sqlite_store_test.cc
  DEPS transeg_core_store opencv_core opencv_imgcodecs SQLite::SQLite3)
transeg_cc_test(NAME sqlite_store_crash_test SRCS sqlite_store_crash_test.cc
  DEPS transeg_core_store opencv_core opencv_imgcodecs TIMEOUT 600)
transeg_cc_test(NAME sqlite_statement_test SRCS sqlite_statement_test.cc
  DEPS transeg_core_store SQLite::SQLite3)
transeg_cc_test(NAME sqlite_schema_test SRCS sqlite_schema_test.cc
  DEPS transeg_core_store SQLite::SQLite3)
transeg_cc_test(NAME job_board_test SRCS job_board_test.cc DEPS transeg_core_store absl::time)
transeg_cc_test(NAME store_location_test SRCS store_location_test.cc DEPS transeg_core_store)
transeg_cc_test(NAME store_copy_test SRCS store_copy_test.cc DEPS transeg_core_store opencv_core)
