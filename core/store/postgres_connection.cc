#include "core/store/postgres_connection.h"

#include <endian.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/strip.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// Type Oids of pg_type (catalog/pg_type_d.h is a server header; these
// numbers are fixed since PostgreSQL 7).
constexpr Oid kInt8Oid = 20;
constexpr Oid kTextOid = 25;
constexpr Oid kByteaOid = 17;
constexpr Oid kFloat8Oid = 701;

// The value of option `name` in a libpq option array, "" when unset.
std::string OptionValue(const PQconninfoOption* options, const char* name) {
  if (options == nullptr) return "";
  for (const PQconninfoOption* o = options; o->keyword != nullptr; ++o) {
    if (std::strcmp(o->keyword, name) == 0 && o->val != nullptr) return o->val;
  }
  return "";
}

// libpq's message of `conn` as one trimmed line.
std::string OneLine(absl::string_view message) {
  std::string line = absl::StrReplaceAll(absl::StripAsciiWhitespace(message),
                                         {{"\n\t", " "}, {"\n", "; "}});
  return line;
}

// The first words of a statement, for messages (statements hold no values).
absl::string_view StatementHead(absl::string_view sql) {
  sql = absl::StripLeadingAsciiWhitespace(sql);
  constexpr size_t kHead = 60;
  return sql.size() <= kHead ? sql : sql.substr(0, kHead);
}

// Attempt `attempt` (>= 2) of a transaction that lost a conflict sleeps a
// random time up to 2^attempt ms, so that the losers of one conflict do not
// collide again in lockstep.
void BackOff(int attempt) {
  thread_local std::minstd_rand rng(std::random_device{}());
  std::uniform_int_distribution<int> ms(0, 1 << attempt);
  std::this_thread::sleep_for(std::chrono::milliseconds(ms(rng)));
}

}  // namespace

absl::StatusOr<PgConninfo> PgConninfo::Parse(std::string conninfo) {
  char* error = nullptr;
  PQconninfoOption* options = PQconninfoParse(conninfo.c_str(), &error);
  if (options == nullptr) {
    // libpq's message may quote the string, password included.
    PQfreemem(error);
    return absl::InvalidArgumentError(
        "cannot parse the PostgreSQL connection string (not shown: it may "
        "hold a password)");
  }
  PQconninfoOption* defaults = PQconndefaults();
  auto value = [&](const char* name) {
    std::string v = OptionValue(options, name);
    return v.empty() ? OptionValue(defaults, name) : v;
  };
  PgConninfo info;
  std::string host = value("host");
  if (host.empty()) host = value("hostaddr");
  if (host.empty()) host = "local-socket";
  std::string port = value("port");
  if (port.empty()) port = "5432";
  std::string dbname = value("dbname");
  if (dbname.empty()) dbname = value("user");
  info.where_ = absl::StrCat(host, ":", port, "/", dbname);
  info.password_ = OptionValue(options, "password");
  info.conninfo_ = std::move(conninfo);
  PQconninfoFree(options);
  PQconninfoFree(defaults);
  return info;
}

std::string PgConninfo::Scrub(std::string message) const {
  if (password_.empty()) return message;
  return absl::StrReplaceAll(message, {{password_, "***"}});
}

PgValue::PgValue(std::nullopt_t) : null_(true) {}

PgValue::PgValue(int64_t value) : type_(kInt8Oid) {
  const uint64_t big_endian = htobe64(static_cast<uint64_t>(value));
  bytes_.assign(reinterpret_cast<const char*>(&big_endian), 8);
}

PgValue::PgValue(double value) : type_(kFloat8Oid) {
  uint64_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  const uint64_t big_endian = htobe64(bits);
  bytes_.assign(reinterpret_cast<const char*>(&big_endian), 8);
}

PgValue::PgValue(std::optional<double> value)
    : PgValue(value ? PgValue(*value) : PgValue(std::nullopt)) {}

PgValue::PgValue(absl::string_view value) : type_(kTextOid), bytes_(value) {}

PgValue PgValue::Bytes(absl::string_view bytes) {
  PgValue value;
  value.type_ = kByteaOid;  // Binary format: the bytes as they are.
  value.bytes_ = std::string(bytes);
  return value;
}

int64_t PgResult::affected_rows() const {
  const char* n = PQcmdTuples(result_.get());
  int64_t value = 0;
  std::from_chars(n, n + std::strlen(n), value);
  return value;
}

std::string PgResult::Text(int row, int col) const {
  return std::string(PQgetvalue(result_.get(), row, col),
                     PQgetlength(result_.get(), row, col));
}

std::string PgResult::Bytes(int row, int col) const {
  size_t length = 0;
  unsigned char* bytes =
      PQunescapeBytea(reinterpret_cast<const unsigned char*>(
                          PQgetvalue(result_.get(), row, col)),
                      &length);
  if (bytes == nullptr) return std::string();  // Out of memory.
  std::string out(reinterpret_cast<const char*>(bytes), length);
  PQfreemem(bytes);
  return out;
}

int64_t PgResult::Int(int row, int col) const {
  const char* p = PQgetvalue(result_.get(), row, col);
  int64_t value = 0;
  std::from_chars(p, p + PQgetlength(result_.get(), row, col), value);
  return value;
}

double PgResult::Real(int row, int col) const {
  const absl::string_view text(PQgetvalue(result_.get(), row, col),
                               PQgetlength(result_.get(), row, col));
  // PostgreSQL's spellings of the values from_chars may not read.
  if (text == "Infinity") return std::numeric_limits<double>::infinity();
  if (text == "-Infinity") return -std::numeric_limits<double>::infinity();
  if (text == "NaN") return std::numeric_limits<double>::quiet_NaN();
  double value = 0;
  std::from_chars(text.data(), text.data() + text.size(), value);
  return value;
}

std::optional<double> PgResult::OptionalReal(int row, int col) const {
  if (IsNull(row, col)) return std::nullopt;
  return Real(row, col);
}

std::string PgConnection::Option(const std::string& keyword) const {
  std::string value;
  PQconninfoOption* options = PQconninfo(conn_);
  for (PQconninfoOption* o = options; o != nullptr && o->keyword != nullptr;
       ++o) {
    if (keyword == o->keyword && o->val != nullptr) value = o->val;
  }
  PQconninfoFree(options);
  return value;
}

absl::StatusOr<std::unique_ptr<PgConnection>> PgConnection::Open(
    const PgConninfo& info, int connect_timeout_s) {
  // Ours come first so that the connection string's own settings win.
  // Only connecting had a bound: over TCP, a server that vanishes without a
  // FIN or RST (a partition, a dead node) would hold a statement until the
  // kernel gave up on the socket, minutes later. Keepalives probe an idle
  // connection after 10 s, every 5 s, 3 times; tcp_user_timeout drops one
  // whose sent data stays unacknowledged for 30 s. Both end as a lost
  // connection (UNAVAILABLE), which the pool replaces. Ignored on a Unix
  // socket.
  const std::string timeout = absl::StrCat(connect_timeout_s);
  const char* const keywords[] = {"connect_timeout",
                                  "application_name",
                                  "keepalives",
                                  "keepalives_idle",
                                  "keepalives_interval",
                                  "keepalives_count",
                                  "tcp_user_timeout",
                                  "dbname",
                                  nullptr};
  const char* const values[] = {
      timeout.c_str(),         "transeg", "1", "10", "5", "3", "30000",
      info.conninfo().c_str(), nullptr};
  PGconn* conn = PQconnectdbParams(keywords, values, /*expand_dbname=*/1);
  if (conn == nullptr) {
    return absl::UnavailableError(absl::StrCat(
        "cannot connect to PostgreSQL at ", info.where(), ": out of memory"));
  }
  if (PQstatus(conn) != CONNECTION_OK) {
    absl::Status status = absl::UnavailableError(
        absl::StrCat("cannot connect to PostgreSQL at ", info.where(), ": ",
                     info.Scrub(OneLine(PQerrorMessage(conn)))));
    PQfinish(conn);
    return status;
  }
  // Notices ("relation already exists, skipping") would go to stderr.
  PQsetNoticeProcessor(
      conn, [](void*, const char*) {}, nullptr);
  std::unique_ptr<PgConnection> connection(new PgConnection(conn, info));
  // Shortest-exact float output (PostgreSQL >= 12 for any value > 0), so a
  // double read back as text is the double that was stored.
  TRANSEG_RETURN_IF_ERROR(
      connection->Exec("SET extra_float_digits = 3").status());
  // PutFrame acknowledges after COMMIT, which must mean "flushed": a server
  // configured with synchronous_commit = off would acknowledge frames that a
  // crash can still lose. "local", "remote_write", "on" and "remote_apply"
  // all flush the local WAL first and are left as configured.
  TRANSEG_ASSIGN_OR_RETURN(
      PgResult sync,
      connection->Exec("SELECT current_setting('synchronous_commit')"));
  if (sync.Text(0, 0) == "off") {
    TRANSEG_RETURN_IF_ERROR(
        connection->Exec("SET synchronous_commit = on").status());
  }
  return connection;
}

absl::StatusOr<PgResult> PgConnection::Exec(
    absl::string_view sql, std::initializer_list<PgValue> params) {
  std::vector<Oid> types;
  std::vector<const char*> values;
  std::vector<int> lengths;
  std::vector<int> formats;
  for (const PgValue& p : params) {
    types.push_back(p.type_);
    values.push_back(p.null_ ? nullptr : p.bytes_.data());
    lengths.push_back(static_cast<int>(p.bytes_.size()));
    formats.push_back(1);  // binary
  }
  const std::string text(sql);
  PGresult* result = PQexecParams(
      conn_, text.c_str(), static_cast<int>(params.size()), types.data(),
      values.data(), lengths.data(), formats.data(), /*resultFormat=*/0);
  const ExecStatusType status =
      result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) {
    return PgResult(result);
  }
  absl::Status error = Error(result, sql);
  PQclear(result);
  return error;
}

absl::Status PgConnection::ExecScript(const char* sql) {
  PGresult* result = PQexec(conn_, sql);
  const ExecStatusType status =
      result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  absl::Status error = absl::OkStatus();
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
    error = Error(result, sql);
  }
  PQclear(result);
  return error;
}

bool PgConnection::InTransaction() const {
  const PGTransactionStatusType status = PQtransactionStatus(conn_);
  return status == PQTRANS_INTRANS || status == PQTRANS_INERROR;
}

bool PgConnection::Reusable() const {
  return PQstatus(conn_) == CONNECTION_OK &&
         PQtransactionStatus(conn_) == PQTRANS_IDLE;
}

absl::Status PgConnection::Error(const PGresult* result,
                                 absl::string_view sql) const {
  const char* field = result != nullptr
                          ? PQresultErrorField(result, PG_DIAG_SQLSTATE)
                          : nullptr;
  const absl::string_view code = field != nullptr ? field : "";
  const char* primary =
      result != nullptr ? PQresultErrorField(result, PG_DIAG_MESSAGE_PRIMARY)
                        : nullptr;
  const std::string message = info_.Scrub(
      OneLine(primary != nullptr ? primary : PQerrorMessage(conn_)));
  const std::string& where = info_.where();
  // Class 08 is a connection exception; 57P01-57P03 are the server shutting
  // down, crashing or starting: all say "try again later", as does a
  // connection that libpq found closed (no SQLSTATE then).
  if (PQstatus(conn_) == CONNECTION_BAD || absl::StartsWith(code, "08") ||
      code == "57P01" || code == "57P02" || code == "57P03") {
    return absl::UnavailableError(
        absl::StrCat("PostgreSQL at ", where, " is unavailable: ", message));
  }
  const std::string state =
      code.empty() ? std::string("none") : std::string(code);
  if (code == "53100") {
    // The same words as the SQLite store's full disk, naming what to grow.
    return absl::ResourceExhaustedError(
        absl::StrCat("no space left for the store: PostgreSQL at ", where,
                     " has a full disk (SQLSTATE 53100: ", message, ")"));
  }
  if (absl::StartsWith(code, "53")) {
    return absl::ResourceExhaustedError(
        absl::StrCat("PostgreSQL at ", where, " is out of resources (SQLSTATE ",
                     state, ": ", message, ")"));
  }
  if (code == "40001" || code == "40P01") {
    return absl::AbortedError(
        absl::StrCat("PostgreSQL at ", where,
                     ": the transaction lost a conflict with "
                     "another writer (SQLSTATE ",
                     state, ": ", message, ")"));
  }
  if (absl::StartsWith(code, "22")) {
    return absl::InvalidArgumentError(
        absl::StrCat("PostgreSQL at ", where, " rejected a value (SQLSTATE ",
                     state, ": ", message, ")"));
  }
  return absl::InternalError(absl::StrCat("PostgreSQL at ", where,
                                          ": SQLSTATE ", state, ": ", message,
                                          " (in: ", StatementHead(sql), ")"));
}

PgConnectionPool::PgConnectionPool(PgConninfo info, int size,
                                   int connect_timeout_s)
    : info_(std::move(info)),
      size_(size),
      connect_timeout_s_(connect_timeout_s) {}

void PgConnectionPool::Add(std::unique_ptr<PgConnection> conn) {
  absl::MutexLock lock(&mu_);
  ++open_;
  idle_.push_back(std::move(conn));
}

absl::StatusOr<PgConnectionPool::Lease> PgConnectionPool::Acquire(
    bool fresh) const {
  std::unique_ptr<PgConnection> closing;  // closed outside the lock
  {
    absl::MutexLock lock(&mu_,
                         absl::Condition(this, &PgConnectionPool::CanLease));
    if (!idle_.empty()) {
      std::unique_ptr<PgConnection> conn = std::move(idle_.back());
      idle_.pop_back();
      if (!fresh) return Lease{std::move(conn), /*reused=*/true};
      closing = std::move(conn);
      --open_;
    }
    ++open_;
  }
  closing.reset();
  absl::StatusOr<std::unique_ptr<PgConnection>> conn =
      PgConnection::Open(info_, connect_timeout_s_);
  if (!conn.ok()) {
    absl::MutexLock lock(&mu_);
    --open_;
    return conn.status();
  }
  return Lease{std::move(*conn), /*reused=*/false};
}

void PgConnectionPool::Release(std::unique_ptr<PgConnection> conn) const {
  if (!conn->Reusable()) {
    conn.reset();
    absl::MutexLock lock(&mu_);
    --open_;
    return;
  }
  absl::MutexLock lock(&mu_);
  idle_.push_back(std::move(conn));
}

void PgConnectionPool::DropIdle() const {
  std::vector<std::unique_ptr<PgConnection>> closing;
  {
    absl::MutexLock lock(&mu_);
    closing.swap(idle_);
    open_ -= static_cast<int>(closing.size());
  }
}

absl::Status PgConnectionPool::Run(
    absl::FunctionRef<absl::Status(PgConnection&)> body) const {
  for (bool retried = false;; retried = true) {
    TRANSEG_ASSIGN_OR_RETURN(Lease lease, Acquire(/*fresh=*/retried));
    absl::Status status = body(*lease.conn);
    const bool stale = absl::IsUnavailable(status) && lease.reused && !retried;
    Release(std::move(lease.conn));
    if (!stale) return status;
    // The connection died while idle: the server restarted or the network
    // was cut, which the other idle connections saw too.
    DropIdle();
  }
}

absl::Status PgConnectionPool::Transact(
    absl::FunctionRef<absl::Status(PgConnection&)> body) const {
  bool fresh = false;
  bool retried_stale = false;
  for (int attempt = 1;;) {
    TRANSEG_ASSIGN_OR_RETURN(Lease lease, Acquire(fresh));
    fresh = false;
    PgConnection& conn = *lease.conn;
    bool commit_sent = false;
    absl::Status status = conn.Exec("BEGIN").status();
    if (status.ok()) status = body(conn);
    if (status.ok()) {
      commit_sent = true;
      status = conn.Exec("COMMIT").status();
    }
    if (!status.ok() && conn.InTransaction()) {
      // A failed ROLLBACK leaves the connection unusable, and Release then
      // closes it, which ends the transaction on the server too.
      conn.Exec("ROLLBACK").IgnoreError();
    }
    const bool reused = lease.reused;
    Release(std::move(lease.conn));
    if (status.ok()) return status;
    if (absl::IsAborted(status) && attempt < kMaxAttempts) {
      ++attempt;
      BackOff(attempt);
      continue;
    }
    if (absl::IsUnavailable(status) && reused && !commit_sent &&
        !retried_stale) {
      DropIdle();
      retried_stale = true;
      fresh = true;
      continue;
    }
    return status;
  }
}

}  // namespace transeg::store
