#include "core/store/sqlite_statement.h"

#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::store {
namespace {

using ::testing::HasSubstr;

// A database file in a fresh directory, with one table t(k, v).
class SqliteStatementTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(sqlite3_open((dir_.path() / "test.db").c_str(), &db_), SQLITE_OK);
    ASSERT_TRUE(
        SqliteExec(db_, "CREATE TABLE t (k INTEGER PRIMARY KEY, v)").ok());
  }
  void TearDown() override { sqlite3_close(db_); }

  void Insert(int64_t k, const std::string& v) {
    absl::StatusOr<SqliteStatement> q =
        SqliteStatement::Prepare(db_, "INSERT INTO t VALUES (?1, ?2)");
    ASSERT_TRUE(q.ok()) << q.status();
    q->Bind(1, k);
    q->Bind(2, v);
    absl::StatusOr<bool> row = q->Step();
    ASSERT_TRUE(row.ok()) << row.status();
    EXPECT_FALSE(*row);
  }
  int64_t Count() {
    absl::StatusOr<SqliteStatement> q =
        SqliteStatement::Prepare(db_, "SELECT count(*) FROM t");
    EXPECT_TRUE(q.ok()) << q.status();
    EXPECT_TRUE(*q->Step());
    return q->Int(0);
  }

  testing::ScopedTempDir dir_;
  sqlite3* db_ = nullptr;
};

TEST_F(SqliteStatementTest, PrepareErrorIsInternalWithSqlitesMessage) {
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_, "SELECT nope FROM t");
  ASSERT_EQ(q.status().code(), absl::StatusCode::kInternal);
  EXPECT_EQ(q.status().message(), "sqlite prepare: no such column: nope");
}

TEST_F(SqliteStatementTest, BindsAndReadsEveryType) {
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_, "SELECT ?1, ?2, ?3, ?4");
  ASSERT_TRUE(q.ok()) << q.status();
  q->Bind(1, int64_t{1} << 40);
  q->Bind(2, 0.25);
  q->Bind(3, std::string("a\0b", 3));  // Text keeps embedded NULs.
  ASSERT_TRUE(*q->Step());
  EXPECT_EQ(q->Int(0), int64_t{1} << 40);
  EXPECT_EQ(q->Real(1), 0.25);
  EXPECT_EQ(q->Text(2), std::string("a\0b", 3));
  EXPECT_TRUE(q->IsNull(3));  // Never bound.
  EXPECT_FALSE(q->IsNull(0));
  EXPECT_EQ(q->Text(3), "");
  EXPECT_FALSE(*q->Step());
}

TEST_F(SqliteStatementTest, CollectRowsReadsEveryRowInOrder) {
  Insert(2, "two");
  Insert(1, "one");
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_, "SELECT k, v FROM t ORDER BY k");
  ASSERT_TRUE(q.ok()) << q.status();
  absl::StatusOr<std::vector<std::string>> rows =
      CollectRows<std::string>(*q, [](const SqliteStatement& row) {
        return absl::StrCat(row.Int(0), "=", row.Text(1));
      });
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_EQ(*rows, (std::vector<std::string>{"1=one", "2=two"}));
}

TEST_F(SqliteStatementTest, CollectRowsStopsAtTheReadersFirstError) {
  Insert(1, "one");
  Insert(2, "two");
  Insert(3, "three");
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_, "SELECT k FROM t ORDER BY k");
  ASSERT_TRUE(q.ok()) << q.status();
  int calls = 0;
  absl::StatusOr<std::vector<int64_t>> rows = CollectRows<int64_t>(
      *q, [&calls](const SqliteStatement& row) -> absl::StatusOr<int64_t> {
        ++calls;
        if (row.Int(0) == 2) return absl::DataLossError("row 2");
        return row.Int(0);
      });
  EXPECT_EQ(rows.status(), absl::DataLossError("row 2"));
  EXPECT_EQ(calls, 2);
}

TEST_F(SqliteStatementTest, CollectRowsReportsAStepError) {
  Insert(1, "one");
  // abs() of the smallest integer overflows when the row is computed.
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_,
                               "SELECT abs(-9223372036854775807 - k) "
                               "FROM t");
  ASSERT_TRUE(q.ok()) << q.status();
  absl::StatusOr<std::vector<int64_t>> rows = CollectRows<int64_t>(
      *q, [](const SqliteStatement& row) { return row.Int(0); });
  ASSERT_EQ(rows.status().code(), absl::StatusCode::kInternal);
  EXPECT_EQ(rows.status().message(), "sqlite step: integer overflow");
}

TEST_F(SqliteStatementTest, CommittedTransactionKeepsItsRows) {
  {
    absl::StatusOr<SqliteTransaction> transaction =
        SqliteTransaction::Begin(db_);
    ASSERT_TRUE(transaction.ok()) << transaction.status();
    Insert(1, "one");
    ASSERT_TRUE(transaction->Commit().ok());
  }
  EXPECT_EQ(Count(), 1);
}

TEST_F(SqliteStatementTest, TransactionNotCommittedLeavesNoRow) {
  {
    absl::StatusOr<SqliteTransaction> transaction =
        SqliteTransaction::Begin(db_);
    ASSERT_TRUE(transaction.ok()) << transaction.status();
    Insert(1, "one");
    EXPECT_EQ(Count(), 1);  // Visible inside the transaction only.
  }
  EXPECT_EQ(Count(), 0);
  EXPECT_TRUE(sqlite3_get_autocommit(db_));  // Nothing left open.
}

TEST_F(SqliteStatementTest, MovedTransactionStillRollsBack) {
  {
    absl::StatusOr<SqliteTransaction> transaction =
        SqliteTransaction::Begin(db_);
    ASSERT_TRUE(transaction.ok()) << transaction.status();
    Insert(1, "one");
    SqliteTransaction moved = std::move(*transaction);
  }
  EXPECT_EQ(Count(), 0);
  EXPECT_TRUE(sqlite3_get_autocommit(db_));
}

TEST_F(SqliteStatementTest, FailedCommitReportsSqlitesErrorAndRollsBack) {
  ASSERT_TRUE(SqliteExec(db_,
                         "PRAGMA foreign_keys = ON;"
                         "CREATE TABLE child (k REFERENCES t(k) "
                         "DEFERRABLE INITIALLY DEFERRED)")
                  .ok());
  {
    absl::StatusOr<SqliteTransaction> transaction =
        SqliteTransaction::Begin(db_);
    ASSERT_TRUE(transaction.ok()) << transaction.status();
    Insert(1, "one");
    ASSERT_TRUE(SqliteExec(db_, "INSERT INTO child VALUES (2)").ok());
    // The deferred foreign key is checked, and fails, at COMMIT.
    absl::Status commit = transaction->Commit();
    ASSERT_EQ(commit.code(), absl::StatusCode::kInternal);
    EXPECT_EQ(commit.message(), "sqlite: FOREIGN KEY constraint failed");
  }
  EXPECT_EQ(Count(), 0);
  EXPECT_TRUE(sqlite3_get_autocommit(db_));
}

TEST_F(SqliteStatementTest, BeginFailsWhileAnotherConnectionWrites) {
  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open((dir_.path() / "test.db").c_str(), &other), SQLITE_OK);
  ASSERT_TRUE(SqliteExec(other, "BEGIN IMMEDIATE").ok());
  absl::StatusOr<SqliteTransaction> transaction = SqliteTransaction::Begin(db_);
  EXPECT_EQ(transaction.status(),
            absl::InternalError("sqlite: database is locked"));
  sqlite3_close(other);  // Rolls its transaction back.
}

TEST_F(SqliteStatementTest, FullDatabaseIsResourceExhaustedNamingTheDirectory) {
  // max_page_count makes SQLite answer SQLITE_FULL as on a full disk.
  ASSERT_TRUE(SqliteExec(db_, "PRAGMA max_page_count = 2").ok());
  absl::StatusOr<SqliteStatement> q =
      SqliteStatement::Prepare(db_, "INSERT INTO t VALUES (1, ?1)");
  ASSERT_TRUE(q.ok()) << q.status();
  q->Bind(1, std::string(1 << 16, 'x'));
  absl::StatusOr<bool> step = q->Step();
  ASSERT_EQ(step.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(step.status().message()),
              HasSubstr(absl::StrCat("no space left for the store: data "
                                     "directory ",
                                     dir_.path().string(),
                                     " is full (sqlite "
                                     "step: database or disk is full)")));
}

TEST_F(SqliteStatementTest, ExecNamesWhatFailed) {
  EXPECT_EQ(SqliteExec(db_, "DROP TABLE nope", "cannot tidy"),
            absl::InternalError("cannot tidy: no such table: nope"));
}

}  // namespace
}  // namespace transeg::store
