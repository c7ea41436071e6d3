// File: tests/testing/postgres_server.h
//
// A real PostgreSQL server for tests, never a mock: `initdb` makes a cluster
// in a new temporary directory and `postgres` runs as a child of the test
// process, listening only on 127.0.0.1 at a free port, with fsync on and
// password (SCRAM) authentication, so that tests see what a deployment
// sees. initdb refuses to run as root, so under root (CI) both run as
// `nobody`, in a directory chowned to it; a normal user runs them as itself.
// The postmaster gets SIGQUIT (immediate shutdown) if the test process dies,
// so not even a crashed test leaves a server behind.
//
// One server per test binary, a fresh database per test (CreateDatabase,
// about 0.2 s) keeps a suite fast: a server takes about 1.5 s to start.
//
// Example:
//   TRANSEG_REQUIRE_POSTGRES(server);           // in a test or SetUp()
//   absl::StatusOr<std::string> db = server->CreateDatabase();
//   ASSERT_TRUE(db.ok()) << db.status();
//   auto store = store::OpenPostgresStore({.conninfo = *db, ...});
#ifndef TRANSEG_TESTS_TESTING_POSTGRES_SERVER_H_
#define TRANSEG_TESTS_TESTING_POSTGRES_SERVER_H_

#include <sys/types.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gtest/gtest.h"

namespace transeg::testing {

class PostgresServer {
 public:
  // The directory holding initdb and postgres: $TRANSEG_POSTGRES_BIN when
  // set, else the newest /usr/lib/postgresql/<version>/bin (Debian's
  // layout). Errors: NOT_FOUND naming the Debian package to install.
  static absl::StatusOr<std::filesystem::path> FindBinaries();

  // Makes a cluster in a new directory under `parent` (default: the system
  // temporary directory; under root it must be traversable by `nobody`) and
  // starts the server. Returns once it accepts connections.
  // Errors: NOT_FOUND when PostgreSQL is not installed (FindBinaries);
  // INTERNAL, with the end of the server's log, when initdb or the server
  // fails.
  static absl::StatusOr<std::unique_ptr<PostgresServer>> Start(
      const std::filesystem::path& parent = {});

  // Stops the server at once (immediate shutdown, SIGKILL after 10 s) and
  // removes its directory. No process of it is left.
  ~PostgresServer();
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  // "postgresql://transeg:<password>@127.0.0.1:<port>/<database>".
  std::string Conninfo(const std::string& database = "postgres") const;
  int port() const { return port_; }
  // The superuser's password, random per server.
  const std::string& password() const { return password_; }
  // The postmaster's process id; -1 while stopped.
  pid_t pid() const { return pid_; }
  // The cluster directory.
  const std::filesystem::path& dir() const { return dir_; }
  // The postmaster and every process it has started; empty while stopped.
  std::vector<pid_t> Processes() const;
  // True while process `pid` exists and is not a zombie.
  static bool IsAlive(pid_t pid);

  // Creates a new, empty database and returns its Conninfo. Its default
  // collation is ICU "en-US" where the server has ICU (Debian's has), so
  // that code that relies on byte order without saying so fails here.
  // Errors: INTERNAL with the server's message.
  absl::StatusOr<std::string> CreateDatabase();

  // Fast shutdown (SIGINT: sessions are ended, a checkpoint is written);
  // returns when the postmaster has exited. No-op when stopped.
  absl::Status Stop();

  // SIGKILLs the postmaster and every process it started: a crash, after
  // which a restart runs WAL recovery. Returns once they are all gone.
  // No-op when stopped.
  absl::Status Kill();

  // Starts the server again on the same port and data (stopping it first
  // when it runs). Returns once it accepts connections (after recovery when
  // it was killed).
  absl::Status Restart();

 private:
  PostgresServer() = default;

  // Starts the postmaster on port_ and waits until it accepts connections.
  absl::Status Launch();
  // The last lines of the server's log, for messages.
  std::string LogTail() const;

  std::filesystem::path bin_;
  std::filesystem::path dir_;
  std::string password_;
  int port_ = 0;
  pid_t pid_ = -1;
  // The account that runs the server when the test process is root.
  bool drop_root_ = false;
  uid_t uid_ = 0;
  gid_t gid_ = 0;
  int databases_created_ = 0;
};

// The test binary's one server, started on first use (from the thread that
// runs the tests: the postmaster dies with the thread that started it) and
// stopped at exit. Errors: those of PostgresServer::Start, every call.
absl::StatusOr<PostgresServer*> SharedPostgresServer();

}  // namespace transeg::testing

// Declares `::transeg::testing::PostgresServer* var`, the shared server.
// Skips the current test, naming the missing package, when PostgreSQL is
// not installed; fails it when PostgreSQL is installed but does not start
// (a test that cannot fail would hide that).
#define TRANSEG_REQUIRE_POSTGRES(var)                          \
  auto var##_or_ = ::transeg::testing::SharedPostgresServer(); \
  if (absl::IsNotFound(var##_or_.status())) {                  \
    GTEST_SKIP() << var##_or_.status().message();              \
  }                                                            \
  ASSERT_TRUE(var##_or_.ok()) << var##_or_.status();           \
  ::transeg::testing::PostgresServer* const var = *var##_or_

#endif  // TRANSEG_TESTS_TESTING_POSTGRES_SERVER_H_
