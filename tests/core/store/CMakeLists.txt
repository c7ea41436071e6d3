transeg_cc_test(NAME file_blob_store_test SRCS file_blob_store_test.cc DEPS transeg_core_store)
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
