// File: core/store/postgres_connection.h
//
// The PostgreSQL store's handles on libpq, internal to core/store:
//   PgConninfo        a parsed connection string and how messages name it
//                     ("host:port/db", never the password);
//   PgValue           one statement parameter ($1, $2, ...), sent apart from
//                     the SQL text, so no value is ever parsed as SQL;
//   PgResult          the rows of one statement, cleared on destruction;
//   PgConnection      one PGconn, closed on destruction;
//   PgConnectionPool  a few connections shared by threads, with the retry
//                     rules of docs/store.md ("PostgreSQL").
//
// Every failure is a Status (PgConnection::Exec lists the mapping). The
// statements a store runs are string literals; values travel only as
// PgValues.
#ifndef TRANSEG_CORE_STORE_POSTGRES_CONNECTION_H_
#define TRANSEG_CORE_STORE_POSTGRES_CONNECTION_H_

#include <libpq-fe.h>

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"

namespace transeg::store {

// A libpq connection string, URI ("postgresql://user:pw@host:port/db") or
// key=value ("host=... port=... dbname=... password=...").
class PgConninfo {
 public:
  // Errors: INVALID_ARGUMENT when libpq cannot parse `conninfo` (the message
  // does not quote it: it may hold a password).
  static absl::StatusOr<PgConninfo> Parse(std::string conninfo);

  const std::string& conninfo() const { return conninfo_; }

  // "host:port/dbname" as libpq will dial it (environment defaults such as
  // PGHOST applied), for messages and logs. Never holds the password.
  const std::string& where() const { return where_; }

  // `message` with every occurrence of the password replaced by "***":
  // libpq is not known to quote it, but a message that leaves the process
  // goes through here anyway.
  std::string Scrub(std::string message) const;

 private:
  PgConninfo() = default;

  std::string conninfo_;
  std::string where_;
  std::string password_;
};

// One parameter of a statement, in PostgreSQL's binary format: BIGINT for
// integers, DOUBLE PRECISION for doubles (bit for bit), TEXT for strings
// (any length, embedded NULs are rejected by the server as invalid text),
// or NULL.
class PgValue {
 public:
  PgValue(std::nullopt_t);                                      // NOLINT: NULL
  PgValue(int64_t value);                                       // NOLINT
  PgValue(int value) : PgValue(static_cast<int64_t>(value)) {}  // NOLINT
  PgValue(double value);                                        // NOLINT
  PgValue(std::optional<double> value);                         // NOLINT
  PgValue(absl::string_view value);                             // NOLINT
  PgValue(const std::string& value)                             // NOLINT
      : PgValue(absl::string_view(value)) {}
  PgValue(const char* value) : PgValue(absl::string_view(value)) {}  // NOLINT

  // A BYTEA: any bytes, NULs and invalid UTF-8 included (serialized
  // requests and results of the job board).
  static PgValue Bytes(absl::string_view bytes);

 private:
  PgValue() = default;

  friend class PgConnection;

  unsigned int type_ = 0;  // the Oid libpq sends; 0 for NULL
  bool null_ = false;
  std::string bytes_;
};

// The result of a statement that succeeded. Values are read from PostgreSQL's
// text format; a column read as the wrong type reads as 0. Move-only.
class PgResult {
 public:
  explicit PgResult(PGresult* result) : result_(result) {}

  int rows() const { return PQntuples(result_.get()); }
  // Rows an INSERT, UPDATE or DELETE touched.
  int64_t affected_rows() const;

  bool IsNull(int row, int col) const {
    return PQgetisnull(result_.get(), row, col) != 0;
  }
  std::string Text(int row, int col) const;
  // A BYTEA column's bytes (decoded from PostgreSQL's hex text form).
  std::string Bytes(int row, int col) const;
  int64_t Int(int row, int col) const;
  double Real(int row, int col) const;
  // NULL reads as std::nullopt.
  std::optional<double> OptionalReal(int row, int col) const;

 private:
  struct Clear {
    void operator()(PGresult* r) const { PQclear(r); }
  };
  std::unique_ptr<PGresult, Clear> result_;
};

// One open connection. Not thread-safe: a connection serves one caller at a
// time (PgConnectionPool hands it out).
class PgConnection {
 public:
  // Connects (waiting at most `connect_timeout_s` unless the connection
  // string sets connect_timeout; TCP keepalives after 10 s idle and a 30 s
  // tcp_user_timeout unless it sets those, so a vanished server ends a
  // statement as a lost connection) and prepares the session:
  // synchronous_commit is raised to "on" if the server's default is "off", so
  // that COMMIT returns only after the WAL is flushed; floats print with every
  // digit. Errors: UNAVAILABLE naming info.where() when no connection can be
  // made (refused, unknown host, authentication failed, server starting up or
  // out of connection slots), or the errors of Exec for the session setup.
  static absl::StatusOr<std::unique_ptr<PgConnection>> Open(
      const PgConninfo& info, int connect_timeout_s);

  ~PgConnection() { PQfinish(conn_); }

  // The value of libpq connection option `keyword` in use (PQconninfo), ""
  // when unset or unknown.
  std::string Option(const std::string& keyword) const;
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  // Runs the one statement `sql` with `params` bound to $1, $2, ...
  // (PQexecParams: the values never become part of the SQL text).
  // Errors, each naming where() and, from the server, the SQLSTATE:
  //   UNAVAILABLE: the connection is lost (server stopped or restarted,
  //     network cut; SQLSTATE classes 08 and 57P0x);
  //   RESOURCE_EXHAUSTED: SQLSTATE class 53 (53100: the server's disk is
  //     full; out of memory; too many connections);
  //   ABORTED: serialization failure or deadlock (40001, 40P01): the
  //     transaction was rolled back and may be retried;
  //   INVALID_ARGUMENT: SQLSTATE class 22, a value the server rejects (text
  //     that is not valid UTF-8, a NUL character);
  //   INTERNAL: any other error, with the statement's first words.
  absl::StatusOr<PgResult> Exec(absl::string_view sql,
                                std::initializer_list<PgValue> params = {});

  // Runs `sql`, which may hold several statements and no parameters (schema
  // scripts). Errors: as Exec.
  absl::Status ExecScript(const char* sql);

  // True while a transaction is open (BEGIN was run, or it failed and
  // awaits ROLLBACK).
  bool InTransaction() const;

  // True while the connection is open and outside any transaction: fit to
  // be handed to the next caller.
  bool Reusable() const;

  const PgConninfo& info() const { return info_; }

 private:
  PgConnection(PGconn* conn, PgConninfo info)
      : conn_(conn), info_(std::move(info)) {}

  // The Status of a failed statement (`result` may be null) or connection.
  absl::Status Error(const PGresult* result, absl::string_view sql) const;

  PGconn* const conn_;
  const PgConninfo info_;
};

// Up to `size` connections to one database, opened when first needed and
// shared by every thread of a store. Thread-safe.
class PgConnectionPool {
 public:
  // Most times Transact runs a body that failed ABORTED (serialization
  // failure, deadlock) before it returns that error.
  static constexpr int kMaxAttempts = 5;

  // REQUIRES: size >= 1.
  PgConnectionPool(PgConninfo info, int size, int connect_timeout_s);

  // Puts an open connection (Open's first one) into the pool.
  void Add(std::unique_ptr<PgConnection> conn);

  // Runs `body` on a connection outside any explicit transaction (each
  // statement commits by itself). When `body` fails UNAVAILABLE on a
  // connection that had been idle in the pool, the server has likely
  // restarted since: every idle connection is dropped and `body` runs once
  // more on a new one. So `body` must be safe to run twice (reads are) and
  // must set its outputs anew each run. Waits while `size` connections are
  // in use.
  // Errors: those of PgConnection::Open and of `body`.
  absl::Status Run(absl::FunctionRef<absl::Status(PgConnection&)> body) const;

  // Runs `body` inside BEGIN ... COMMIT (READ COMMITTED) and returns OK only
  // once COMMIT has succeeded. An error of `body` rolls everything back and
  // is returned. `body` is run again, in a new transaction, when it or the
  // COMMIT failed ABORTED (up to kMaxAttempts runs, with a short randomised
  // back-off), and once on a new connection when the connection failed
  // UNAVAILABLE before COMMIT was sent and had been idle in the pool (as for
  // Run). A COMMIT whose answer is lost is UNAVAILABLE and not retried: the
  // transaction may or may not have committed. `body` must set its outputs
  // anew each run.
  absl::Status Transact(
      absl::FunctionRef<absl::Status(PgConnection&)> body) const;

  const PgConninfo& info() const { return info_; }

 private:
  struct Lease {
    std::unique_ptr<PgConnection> conn;
    // It came from idle_ rather than being opened for this caller.
    bool reused = false;
  };

  // An idle connection, or a new one when `fresh` or none is idle; waits
  // while `size_` are in use.
  absl::StatusOr<Lease> Acquire(bool fresh) const;
  // Returns `conn` to idle_ when it is reusable, closes it otherwise.
  void Release(std::unique_ptr<PgConnection> conn) const;
  // Closes every idle connection (after one of them was found dead).
  void DropIdle() const;
  // Whether Acquire can go on: a connection is idle or one more may open.
  bool CanLease() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return !idle_.empty() || open_ < size_;
  }

  const PgConninfo info_;
  const int size_;
  const int connect_timeout_s_;
  mutable absl::Mutex mu_;
  mutable std::vector<std::unique_ptr<PgConnection>> idle_ ABSL_GUARDED_BY(mu_);
  // Connections open: idle plus leased.
  mutable int open_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace transeg::store

#endif  // TRANSEG_CORE_STORE_POSTGRES_CONNECTION_H_
