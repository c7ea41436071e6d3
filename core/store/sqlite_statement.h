// File: core/store/sqlite_statement.h
//
// The SQLite store's handles on one connection, internal to core/store:
//   SqliteStatement    prepare, bind, step and read one statement;
//   CollectRows        every row of a statement, each read into a value;
//   SqliteTransaction  BEGIN IMMEDIATE ... COMMIT, rolled back unless
//                      committed;
//   SqliteExec         a script of statements without results.
// Every failure is SqliteError's Status. None of them locks: the caller
// serialises the use of a connection (SqliteStore holds its mu_).
#ifndef TRANSEG_CORE_STORE_SQLITE_STATEMENT_H_
#define TRANSEG_CORE_STORE_SQLITE_STATEMENT_H_

#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/util/status_macros.h"

namespace transeg::store {

// The Status of a failed SQLite call on `db`, "<what>: <detail>". SQLITE_FULL
// (a write of the database or its WAL hit ENOSPC) is RESOURCE_EXHAUSTED naming
// the data directory, so that clients see "no room" rather than a server fault
// and an operator knows what to grow; SQLite has then rolled the statement
// back, so nothing is acknowledged. Anything else is INTERNAL.
absl::Status SqliteError(sqlite3* db, absl::string_view what,
                         absl::string_view detail);

// Runs the statements of `sql` on `db`, discarding any rows.
// Errors: SqliteError(db, what, SQLite's message).
absl::Status SqliteExec(sqlite3* db, const char* sql,
                        absl::string_view what = "sqlite");

// A prepared statement, finalized on destruction. Move-only.
class SqliteStatement {
 public:
  // Prepares the one statement in `sql`.
  // Errors: SqliteError(db, "sqlite prepare", SQLite's message).
  static absl::StatusOr<SqliteStatement> Prepare(sqlite3* db,
                                                 absl::string_view sql);

  SqliteStatement(SqliteStatement&& other) noexcept
      : db_(other.db_), stmt_(std::exchange(other.stmt_, nullptr)) {}
  SqliteStatement& operator=(SqliteStatement&&) = delete;
  ~SqliteStatement() { sqlite3_finalize(stmt_); }

  // Bind parameter ?i (1-based); text is copied. Unbound parameters are NULL.
  void Bind(int i, int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Bind(int i, double v) { sqlite3_bind_double(stmt_, i, v); }
  void Bind(int i, absl::string_view v) {
    sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()),
                      SQLITE_TRANSIENT);
  }

  // Advances; returns true while a row is available, false once done.
  // Errors: SqliteError(db, "sqlite step", SQLite's message).
  absl::StatusOr<bool> Step();

  // Column `col` (0-based) of the current row.
  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Real(int col) const { return sqlite3_column_double(stmt_, col); }
  std::string Text(int col) const;
  bool IsNull(int col) const {
    return sqlite3_column_type(stmt_, col) == SQLITE_NULL;
  }

 private:
  SqliteStatement(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}

  sqlite3* db_;
  sqlite3_stmt* stmt_;
};

// Steps `q` to its end and returns read(q) of each row, in order. `read`
// returns a Row or an absl::StatusOr<Row>; its first error, or SQLite's,
// is returned instead.
template <typename Row, typename ReadRow>
absl::StatusOr<std::vector<Row>> CollectRows(SqliteStatement& q, ReadRow read) {
  std::vector<Row> rows;
  while (true) {
    TRANSEG_ASSIGN_OR_RETURN(const bool row, q.Step());
    if (!row) return rows;
    if constexpr (std::is_same_v<
                      std::invoke_result_t<ReadRow&, const SqliteStatement&>,
                      absl::StatusOr<Row>>) {
      TRANSEG_ASSIGN_OR_RETURN(Row value, read(std::as_const(q)));
      rows.push_back(std::move(value));
    } else {
      rows.push_back(read(std::as_const(q)));
    }
  }
}

// A write transaction: BEGIN IMMEDIATE takes the database's write lock at
// once (waiting out the busy timeout), so a transaction that began never
// fails later for want of it. Destroying it before a successful Commit rolls
// back everything it did. Move-only.
class SqliteTransaction {
 public:
  // Errors: SqliteError(db, "sqlite", SQLite's message).
  static absl::StatusOr<SqliteTransaction> Begin(sqlite3* db);

  SqliteTransaction(SqliteTransaction&& other) noexcept
      : db_(std::exchange(other.db_, nullptr)) {}
  SqliteTransaction& operator=(SqliteTransaction&&) = delete;
  ~SqliteTransaction();

  // Commits; with synchronous=FULL it returns after the WAL is fsynced.
  // Errors: SqliteError(db, "sqlite", SQLite's message); the transaction is
  // then rolled back on destruction.
  // REQUIRES: Commit has not succeeded before.
  absl::Status Commit();

 private:
  explicit SqliteTransaction(sqlite3* db) : db_(db) {}

  // The connection while the transaction is open; nullptr once committed or
  // moved from.
  sqlite3* db_;
};

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_SQLITE_STATEMENT_H_
