// The libpq wrapper against a real server (postgres_server.h): values
// travel apart from the SQL, SQLSTATEs become the codes the Store contract
// names, the pool retries what it may and only that. The server's own
// fixture is checked here too (no process outlives it).
#include "core/store/postgres_connection.h"

#include <signal.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/testing/postgres_server.h"

namespace transeg::store {
namespace {

using ::transeg::testing::PostgresServer;

bool Contains(absl::string_view haystack, absl::string_view needle) {
  return haystack.find(needle) != absl::string_view::npos;
}

TEST(PgConninfoTest, WhereNamesHostPortAndDatabaseNeverThePassword) {
  const struct {
    const char* conninfo;
    const char* where;
  } cases[] = {
      {"postgresql://frames:s3cret-pw@db.example:6543/transeg",
       "db.example:6543/transeg"},
      {"host=10.0.0.7 port=5433 dbname=prod user=u password=s3cret-pw",
       "10.0.0.7:5433/prod"},
      {"postgresql://u:s3cret-pw@127.0.0.1/", "127.0.0.1:5432/u"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<PgConninfo> info = PgConninfo::Parse(c.conninfo);
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(info->where(), c.where) << c.conninfo;
    EXPECT_EQ(info->Scrub("auth for s3cret-pw failed"), "auth for *** failed");
  }
}

TEST(PgConninfoTest, UnparsableStringIsInvalidArgumentAndNotQuoted) {
  // libpq's own message would quote the URI, password and all.
  absl::StatusOr<PgConninfo> info =
      PgConninfo::Parse("postgresql://u:s3cret-pw@[::1/db");
  EXPECT_EQ(info.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(Contains(info.status().message(), "s3cret-pw")) << info.status();
  EXPECT_EQ(PgConninfo::Parse("nonsense without equals").status().code(),
            absl::StatusCode::kInvalidArgument);
}

class PgConnectionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    TRANSEG_REQUIRE_POSTGRES(server);
    server_ = server;
    absl::StatusOr<std::string> db = server_->CreateDatabase();
    ASSERT_TRUE(db.ok()) << db.status();
    absl::StatusOr<PgConninfo> info = PgConninfo::Parse(*db);
    ASSERT_TRUE(info.ok()) << info.status();
    info_ = std::make_unique<PgConninfo>(*info);
    absl::StatusOr<std::unique_ptr<PgConnection>> conn =
        PgConnection::Open(*info_, 5);
    ASSERT_TRUE(conn.ok()) << conn.status();
    conn_ = *std::move(conn);
  }

  // The Status of a statement that raises `sqlstate`.
  absl::Status Raise(const std::string& sqlstate) {
    return conn_
        ->Exec(absl::StrCat("DO $$ BEGIN RAISE EXCEPTION 'raised' USING "
                            "ERRCODE = '",
                            sqlstate, "'; END $$"))
        .status();
  }

  PostgresServer* server_ = nullptr;
  std::unique_ptr<PgConninfo> info_;
  std::unique_ptr<PgConnection> conn_;
};

// A vanished server ends a statement within bounds: keepalives and
// tcp_user_timeout are on by default, and the connection string still wins.
TEST_F(PgConnectionTest, TcpTimeoutsAreSetUnlessTheStringSetsThem) {
  EXPECT_EQ(conn_->Option("keepalives"), "1");
  EXPECT_EQ(conn_->Option("keepalives_idle"), "10");
  EXPECT_EQ(conn_->Option("tcp_user_timeout"), "30000");
  EXPECT_EQ(conn_->Option("application_name"), "transeg");
  absl::StatusOr<PgConninfo> own = PgConninfo::Parse(
      absl::StrCat(info_->conninfo(),
                   info_->conninfo().find('?') == std::string::npos ? "?" : "&",
                   "keepalives_idle=42&tcp_user_timeout=1234"));
  ASSERT_TRUE(own.ok()) << own.status();
  absl::StatusOr<std::unique_ptr<PgConnection>> conn =
      PgConnection::Open(*own, 5);
  ASSERT_TRUE(conn.ok()) << conn.status();
  EXPECT_EQ((*conn)->Option("keepalives_idle"), "42");
  EXPECT_EQ((*conn)->Option("tcp_user_timeout"), "1234");
  EXPECT_EQ((*conn)->Option("no_such_option"), "");
}

TEST_F(PgConnectionTest, ValuesRoundTripExactly) {
  const int64_t kMin = std::numeric_limits<int64_t>::min();
  const double kValues[] = {721.5377,
                            0.1 + 0.2,
                            5e-324,
                            -0.0,
                            std::numeric_limits<double>::max(),
                            std::numeric_limits<double>::infinity()};
  for (double v : kValues) {
    absl::StatusOr<PgResult> r = conn_->Exec("SELECT $1::float8", {v});
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->Real(0, 0), v);
    EXPECT_EQ(std::signbit(r->Real(0, 0)), std::signbit(v));
  }
  const std::string text = "it's \"quoted\" \\ and \u00e9\u4e16 \n\t";
  absl::StatusOr<PgResult> r = conn_->Exec(
      "SELECT $1::bigint, $2::text, $3::float8 IS NULL, $4::bigint, "
      "$3::float8",
      {kMin, text, std::nullopt, 7});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->Int(0, 0), kMin);
  EXPECT_EQ(r->Text(0, 1), text);
  EXPECT_EQ(r->Text(0, 2), "t");
  EXPECT_EQ(r->Int(0, 3), 7);
  EXPECT_FALSE(r->OptionalReal(0, 4).has_value());
}

// A value is never parsed as SQL, whatever it holds.
TEST_F(PgConnectionTest, ValuesAreNeverSql) {
  ASSERT_TRUE(conn_->ExecScript("CREATE TABLE t (v TEXT)").ok());
  const std::string attack = "x'); DROP TABLE t; --";
  ASSERT_TRUE(conn_->Exec("INSERT INTO t VALUES ($1)", {attack}).ok());
  absl::StatusOr<PgResult> r = conn_->Exec("SELECT v FROM t");
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->rows(), 1);
  EXPECT_EQ(r->Text(0, 0), attack);
}

TEST_F(PgConnectionTest, SqlstatesMapToTheStoreCodes) {
  const struct {
    const char* sqlstate;
    absl::StatusCode code;
    const char* words;
  } cases[] = {
      {"53100", absl::StatusCode::kResourceExhausted,
       "no space left for the store"},
      {"53200", absl::StatusCode::kResourceExhausted, "out of resources"},
      {"40001", absl::StatusCode::kAborted, "SQLSTATE 40001"},
      {"40P01", absl::StatusCode::kAborted, "SQLSTATE 40P01"},
      {"22021", absl::StatusCode::kInvalidArgument, "rejected a value"},
      {"42P01", absl::StatusCode::kInternal, "SQLSTATE 42P01: raised"},
      {"XX000", absl::StatusCode::kInternal, "SQLSTATE XX000"},
  };
  for (const auto& c : cases) {
    const absl::Status s = Raise(c.sqlstate);
    EXPECT_EQ(s.code(), c.code) << c.sqlstate << ": " << s;
    EXPECT_TRUE(Contains(s.message(), c.words)) << s;
    EXPECT_TRUE(Contains(s.message(), info_->where())) << s;
    EXPECT_FALSE(Contains(s.message(), server_->password())) << s;
    EXPECT_TRUE(conn_->Reusable()) << c.sqlstate;
  }
}

TEST_F(PgConnectionTest, TextTheServerRejectsIsInvalidArgument) {
  for (const std::string& bad :
       {std::string("\xff\xfe"), std::string("nul\0inside", 10)}) {
    absl::StatusOr<PgResult> r = conn_->Exec("SELECT $1::text", {bad});
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument)
        << r.status();
  }
}

TEST_F(PgConnectionTest, LostConnectionIsUnavailable) {
  absl::StatusOr<PgResult> pid = conn_->Exec("SELECT pg_backend_pid()");
  ASSERT_TRUE(pid.ok()) << pid.status();
  // Another session ends this one, as a server restart would.
  absl::StatusOr<std::unique_ptr<PgConnection>> admin =
      PgConnection::Open(*info_, 5);
  ASSERT_TRUE(admin.ok()) << admin.status();
  ASSERT_TRUE(
      (*admin)
          ->Exec("SELECT pg_terminate_backend($1::int)", {pid->Int(0, 0)})
          .ok());
  absl::StatusOr<PgResult> r = conn_->Exec("SELECT 1");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kUnavailable) << r.status();
  EXPECT_TRUE(Contains(r.status().message(), info_->where())) << r.status();
  EXPECT_FALSE(conn_->Reusable());
}

TEST_F(PgConnectionTest, TransactRetriesConflictsAndRollsBackErrors) {
  PgConnectionPool pool(*info_, 2, 5);
  ASSERT_TRUE(conn_->ExecScript("CREATE TABLE t (v BIGINT)").ok());
  int runs = 0;
  absl::Status s = pool.Transact([&](PgConnection& c) -> absl::Status {
    ++runs;
    absl::Status inserted =
        c.Exec("INSERT INTO t VALUES ($1)", {runs}).status();
    if (!inserted.ok()) return inserted;
    if (runs < 3) {
      return c.ExecScript(
          "DO $$ BEGIN RAISE EXCEPTION 'conflict' USING ERRCODE = '40001'; "
          "END $$");
    }
    return absl::OkStatus();
  });
  EXPECT_TRUE(s.ok()) << s;
  EXPECT_EQ(runs, 3);
  // Only the run that committed left its row.
  absl::StatusOr<PgResult> r = conn_->Exec("SELECT v FROM t");
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->rows(), 1);
  EXPECT_EQ(r->Int(0, 0), 3);

  runs = 0;
  s = pool.Transact([&](PgConnection& c) -> absl::Status {
    ++runs;
    return c.ExecScript(
        "DO $$ BEGIN RAISE EXCEPTION 'conflict' USING ERRCODE = '40P01'; "
        "END $$");
  });
  EXPECT_EQ(s.code(), absl::StatusCode::kAborted) << s;
  EXPECT_EQ(runs, PgConnectionPool::kMaxAttempts);

  // Any other error is returned at once, and rolls back.
  runs = 0;
  s = pool.Transact([&](PgConnection& c) -> absl::Status {
    ++runs;
    absl::Status inserted = c.Exec("INSERT INTO t VALUES (99)").status();
    if (!inserted.ok()) return inserted;
    return absl::AlreadyExistsError("the body's own error");
  });
  EXPECT_EQ(s.code(), absl::StatusCode::kAlreadyExists) << s;
  EXPECT_EQ(runs, 1);
  r = conn_->Exec("SELECT count(*) FROM t");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->Int(0, 0), 1);
}

TEST_F(PgConnectionTest, PoolNeverOpensMoreThanItsSize) {
  constexpr int kSize = 2;
  PgConnectionPool pool(*info_, kSize, 5);
  std::atomic<int> inside{0};
  std::atomic<int> most{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 6; ++t) {
    threads.emplace_back([&] {
      absl::Status s = pool.Run([&](PgConnection& c) -> absl::Status {
        const int now = ++inside;
        int seen = most.load();
        while (now > seen && !most.compare_exchange_weak(seen, now)) {
        }
        absl::Status slept = c.Exec("SELECT pg_sleep(0.05)").status();
        --inside;
        return slept;
      });
      if (!s.ok()) ++failures;
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(most.load(), kSize);
}

// After a server restart the pool's idle connections are dead; the next
// call finds out, drops them, and succeeds on a new one.
TEST_F(PgConnectionTest, PoolReplacesConnectionsThatDiedWhileIdle) {
  PgConnectionPool pool(*info_, 2, 5);
  auto select_one = [](PgConnection& c) { return c.Exec("SELECT 1").status(); };
  ASSERT_TRUE(pool.Run(select_one).ok());
  ASSERT_TRUE(pool.Transact(select_one).ok());
  conn_.reset();
  ASSERT_TRUE(server_->Restart().ok());
  EXPECT_TRUE(pool.Run(select_one).ok());
  ASSERT_TRUE(server_->Restart().ok());
  EXPECT_TRUE(pool.Transact(select_one).ok());
}

TEST_F(PgConnectionTest, ConnectFailuresAreUnavailableWithoutThePassword) {
  absl::StatusOr<PgConninfo> wrong_password = PgConninfo::Parse(
      absl::StrCat("postgresql://transeg:not-", server_->password(),
                   "@127.0.0.1:", server_->port(), "/postgres"));
  ASSERT_TRUE(wrong_password.ok());
  absl::StatusOr<std::unique_ptr<PgConnection>> conn =
      PgConnection::Open(*wrong_password, 5);
  EXPECT_EQ(conn.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_TRUE(
      Contains(conn.status().message(),
               absl::StrCat("127.0.0.1:", server_->port(), "/postgres")))
      << conn.status();
  EXPECT_TRUE(Contains(conn.status().message(), "password authentication"))
      << conn.status();
  EXPECT_FALSE(Contains(conn.status().message(), server_->password()))
      << conn.status();
}

// The fixture: a killed server's processes are all gone, it restarts with
// recovery, and its destructor leaves no process behind.
TEST(PostgresServerTest, KillRestartAndDestroyLeaveNoProcess) {
  absl::StatusOr<std::unique_ptr<PostgresServer>> server =
      PostgresServer::Start();
  if (absl::IsNotFound(server.status())) {
    GTEST_SKIP() << server.status().message();
  }
  ASSERT_TRUE(server.ok()) << server.status();
  std::vector<pid_t> processes = (*server)->Processes();
  ASSERT_GT(processes.size(), 1u) << "postmaster and its helpers";
  ASSERT_TRUE((*server)->Kill().ok());
  for (pid_t pid : processes) {
    EXPECT_FALSE(PostgresServer::IsAlive(pid)) << pid;
  }
  ASSERT_TRUE((*server)->Restart().ok());
  absl::StatusOr<std::string> db = (*server)->CreateDatabase();
  ASSERT_TRUE(db.ok()) << db.status();
  processes = (*server)->Processes();
  const std::filesystem::path dir = (*server)->dir();
  server->reset();
  for (pid_t pid : processes) {
    EXPECT_FALSE(PostgresServer::IsAlive(pid)) << pid;
  }
  EXPECT_FALSE(std::filesystem::exists(dir));
}

}  // namespace
}  // namespace transeg::store
