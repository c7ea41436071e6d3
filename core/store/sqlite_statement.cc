#include "core/store/sqlite_statement.h"

#include <filesystem>

#include "absl/strings/str_cat.h"

namespace transeg::store {

absl::Status SqliteError(sqlite3* db, absl::string_view what,
                         absl::string_view detail) {
  if (sqlite3_errcode(db) == SQLITE_FULL) {
    const char* file = sqlite3_db_filename(db, "main");
    const std::filesystem::path dir =
        file != nullptr ? std::filesystem::path(file).parent_path()
                        : std::filesystem::path();
    return absl::ResourceExhaustedError(
        absl::StrCat("no space left for the store: data directory ",
                     dir.string(), " is full (", what, ": ", detail, ")"));
  }
  return absl::InternalError(absl::StrCat(what, ": ", detail));
}

absl::Status SqliteExec(sqlite3* db, const char* sql, absl::string_view what) {
  char* error = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &error) != SQLITE_OK) {
    absl::Status status = SqliteError(db, what, error ? error : "?");
    sqlite3_free(error);
    return status;
  }
  return absl::OkStatus();
}

absl::StatusOr<SqliteStatement> SqliteStatement::Prepare(
    sqlite3* db, absl::string_view sql) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db, sql.data(), static_cast<int>(sql.size()), &stmt,
                         nullptr) != SQLITE_OK) {
    return SqliteError(db, "sqlite prepare", sqlite3_errmsg(db));
  }
  return SqliteStatement(db, stmt);
}

absl::StatusOr<bool> SqliteStatement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqliteError(db_, "sqlite step", sqlite3_errmsg(db_));
}

std::string SqliteStatement::Text(int col) const {
  const auto* p =
      reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
  return p == nullptr ? std::string()
                      : std::string(p, sqlite3_column_bytes(stmt_, col));
}

absl::StatusOr<SqliteTransaction> SqliteTransaction::Begin(sqlite3* db) {
  TRANSEG_RETURN_IF_ERROR(SqliteExec(db, "BEGIN IMMEDIATE"));
  return SqliteTransaction(db);
}

SqliteTransaction::~SqliteTransaction() {
  // A failed ROLLBACK leaves nothing to do: SQLite has then already ended
  // the transaction (it rolls back by itself on SQLITE_FULL and I/O errors).
  if (db_ != nullptr) SqliteExec(db_, "ROLLBACK").IgnoreError();
}

absl::Status SqliteTransaction::Commit() {
  TRANSEG_RETURN_IF_ERROR(SqliteExec(db_, "COMMIT"));
  db_ = nullptr;
  return absl::OkStatus();
}

}  // namespace transeg::store
