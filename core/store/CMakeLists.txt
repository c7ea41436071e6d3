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

# The PostgreSQL back end (replicas), its own target so that
# transeg_core_store, the embedded store, never links libpq.
transeg_cc_library(NAME transeg_core_store_postgres
  SRCS
    postgres_connection.cc
    postgres_schema.cc
    postgres_store.cc
  DEPS transeg_core_store PostgreSQL::PostgreSQL absl::status absl::statusor
       absl::synchronization
  PRIVATE_DEPS transeg_core_io transeg_core_util absl::strings)
