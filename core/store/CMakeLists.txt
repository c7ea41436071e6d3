transeg_cc_library(NAME transeg_core_store
  SRCS
    blob_store.cc
    file_blob_store.cc
    sqlite_schema.cc
    sqlite_statement.cc
    sqlite_store.cc
    store.cc
    upload_checks.cc
  DEPS transeg_core_util absl::status absl::statusor
  PRIVATE_DEPS transeg_core_io absl::strings absl::synchronization SQLite::SQLite3)
