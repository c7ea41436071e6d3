transeg_cc_library(NAME transeg_core_store
  SRCS
    blob_store.cc
    file_blob_store.cc
    job_board.cc
    memory_job_board.cc
    sqlite_schema.cc
    sqlite_statement.cc
    sqlite_store.cc
    store.cc
    store_copy.cc
    store_location.cc
    upload_checks.cc
  DEPS transeg_core_util absl::status absl::statusor absl::time
  PRIVATE_DEPS transeg_core_io absl::strings absl::synchronization SQLite::SQLite3)
# The S3 blob store is its own target so that only the binaries that talk to
# object storage link libcurl; the embedded store (transeg_core_store) stays
# free of it.
transeg_cc_library(NAME transeg_core_store_s3
  SRCS s3_blob_store.cc
  DEPS transeg_core_store absl::status absl::statusor
  PRIVATE_DEPS transeg_core_util absl::base absl::strings absl::synchronization
    CURL::libcurl)

# The PostgreSQL back end (replicas), its own target so that
# transeg_core_store, the embedded store, never links libpq.
transeg_cc_library(NAME transeg_core_store_postgres
  SRCS
    postgres_connection.cc
    postgres_job_board.cc
    postgres_schema.cc
    postgres_store.cc
  DEPS transeg_core_store PostgreSQL::PostgreSQL absl::status absl::statusor
       absl::synchronization
  PRIVATE_DEPS transeg_core_io transeg_core_util absl::strings absl::time)
