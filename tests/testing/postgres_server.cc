#include "tests/testing/postgres_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grp.h>
#include <libpq-fe.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace transeg::testing {
namespace {

using Clock = std::chrono::steady_clock;

constexpr const char* kUser = "transeg";
constexpr const char* kPackage = "postgresql-15";

// A port on 127.0.0.1 that was free a moment ago (the kernel's pick).
absl::StatusOr<int> FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return absl::InternalError("socket() failed");
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  const bool ok =
      ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0;
  ::close(fd);
  if (!ok) return absl::InternalError("cannot find a free port");
  return ntohs(addr.sin_port);
}

// The processes whose parent is `pid` (the postmaster's backends and
// helpers), read from /proc.
std::vector<pid_t> ChildrenOf(pid_t pid) {
  std::vector<pid_t> children;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != name.npos) {
      continue;
    }
    std::ifstream stat(entry.path() / "stat");
    std::string line;
    if (!std::getline(stat, line)) continue;
    // "pid (comm) state ppid ...": comm may hold spaces, so parse after ')'.
    const size_t close = line.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(line.substr(close + 1));
    char state;
    pid_t ppid;
    if (rest >> state >> ppid && ppid == pid) {
      children.push_back(static_cast<pid_t>(std::stol(name)));
    }
  }
  return children;
}

// True while `pid` exists and is not a zombie.
bool Alive(pid_t pid) {
  std::ifstream stat(absl::StrCat("/proc/", pid, "/stat"));
  std::string line;
  if (!std::getline(stat, line)) return false;
  const size_t close = line.rfind(')');
  return close != std::string::npos && close + 2 < line.size() &&
         line[close + 2] != 'Z';
}

// Waits up to `timeout` for child `pid` to exit; true when it did.
bool WaitExit(pid_t pid, std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  while (true) {
    int status = 0;
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid || (r < 0 && errno == ECHILD)) return true;
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

// The argv of a command, as execv wants it; `args` must outlive it.
std::vector<char*> Argv(std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  return argv;
}

// Forks and execs `args` with stdout and stderr appended to `log`, as
// uid/gid when `drop_root`. With `die_with_parent`, the child gets SIGQUIT
// when the thread that forked it ends (the postmaster then shuts down at
// once, taking its backends along). Returns the child's pid.
absl::StatusOr<pid_t> Spawn(std::vector<std::string> args,
                            const std::filesystem::path& log, bool drop_root,
                            uid_t uid, gid_t gid, bool die_with_parent) {
  // Everything the child needs is made before fork: after it, only
  // async-signal-safe calls (the test process may have threads).
  std::vector<char*> argv = Argv(args);
  const std::string log_path = log.string();
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) return absl::InternalError("fork failed");
  if (pid == 0) {
    const int fd =
        ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    const int null = ::open("/dev/null", O_RDONLY);
    if (null >= 0) ::dup2(null, 0);
    // Own process group: a ^C to the test does not reach the server first.
    ::setpgid(0, 0);
    if (drop_root) {
      if (::setgroups(0, nullptr) != 0 || ::setgid(gid) != 0 ||
          ::setuid(uid) != 0) {
        _exit(126);
      }
    }
    // After setuid, which clears it.
    if (die_with_parent) {
      ::prctl(PR_SET_PDEATHSIG, SIGQUIT);
      if (::getppid() != parent) _exit(125);
    }
    ::execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

// Runs `args` to completion (Spawn's rules). Errors: INTERNAL when it does
// not exit 0.
absl::Status RunToEnd(std::vector<std::string> args,
                      const std::filesystem::path& log, bool drop_root,
                      uid_t uid, gid_t gid) {
  const std::string what = args[0];
  absl::StatusOr<pid_t> pid = Spawn(std::move(args), log, drop_root, uid, gid,
                                    /*die_with_parent=*/false);
  if (!pid.ok()) return pid.status();
  int status = 0;
  while (::waitpid(*pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return absl::InternalError(
        absl::StrCat(what, " failed with status ", status));
  }
  return absl::OkStatus();
}

std::string RandomHex(int bytes) {
  std::random_device rd;
  std::string hex;
  for (int i = 0; i < bytes; ++i) {
    absl::StrAppend(&hex, absl::Hex(rd() & 0xff, absl::kZeroPad2));
  }
  return hex;
}

}  // namespace

absl::StatusOr<std::filesystem::path> PostgresServer::FindBinaries() {
  if (const char* env = std::getenv("TRANSEG_POSTGRES_BIN"); env && *env) {
    const std::filesystem::path bin(env);
    if (std::filesystem::exists(bin / "initdb") &&
        std::filesystem::exists(bin / "postgres")) {
      return bin;
    }
    return absl::NotFoundError(
        absl::StrCat("PostgreSQL not found: TRANSEG_POSTGRES_BIN=", env,
                     " holds no initdb and postgres"));
  }
  // The newest installed major version.
  std::filesystem::path best;
  int best_version = -1;
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator("/usr/lib/postgresql", ec)) {
    const std::filesystem::path bin = entry.path() / "bin";
    int version = 0;
    try {
      version = std::stoi(entry.path().filename().string());
    } catch (...) {
      continue;
    }
    if (version > best_version && std::filesystem::exists(bin / "initdb") &&
        std::filesystem::exists(bin / "postgres")) {
      best = bin;
      best_version = version;
    }
  }
  if (best_version < 0) {
    return absl::NotFoundError(absl::StrCat(
        "PostgreSQL not installed: no /usr/lib/postgresql/<version>/bin/"
        "initdb (apt-get install ",
        kPackage,
        ", or see deploy/install-deps.sh; TRANSEG_POSTGRES_BIN "
        "names another directory)"));
  }
  return best;
}

absl::StatusOr<std::unique_ptr<PostgresServer>> PostgresServer::Start(
    const std::filesystem::path& parent) {
  absl::StatusOr<std::filesystem::path> bin = FindBinaries();
  if (!bin.ok()) return bin.status();
  std::unique_ptr<PostgresServer> server(new PostgresServer());
  server->bin_ = *bin;
  std::error_code ec;
  const std::filesystem::path base =
      parent.empty() ? std::filesystem::temp_directory_path(ec) : parent;
  std::string pattern = (base / "transeg-pg-XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) {
    return absl::InternalError(
        absl::StrCat("cannot create ", pattern, ": ", std::strerror(errno)));
  }
  server->dir_ = pattern;
  if (::geteuid() == 0) {
    // initdb: "cannot be run as root".
    const passwd* nobody = ::getpwnam("nobody");
    if (nobody == nullptr) {
      return absl::InternalError("running as root and there is no user nobody");
    }
    server->drop_root_ = true;
    server->uid_ = nobody->pw_uid;
    server->gid_ = nobody->pw_gid;
    if (::chown(server->dir_.c_str(), server->uid_, server->gid_) != 0) {
      return absl::InternalError(absl::StrCat(
          "cannot chown ", server->dir_.string(), ": ", std::strerror(errno)));
    }
  }
  server->password_ = RandomHex(12);
  const std::filesystem::path pwfile = server->dir_ / "pwfile";
  {
    std::ofstream out(pwfile);
    out << server->password_ << "\n";
  }
  ::chmod(pwfile.c_str(), 0600);
  if (server->drop_root_) ::chown(pwfile.c_str(), server->uid_, server->gid_);

  // --no-sync: initdb's own fsync of the new files, not the server's.
  absl::Status initdb =
      RunToEnd({(server->bin_ / "initdb").string(), "-D",
                (server->dir_ / "data").string(), "-U", kUser,
                absl::StrCat("--pwfile=", pwfile.string()),
                "--auth-local=trust", "--auth-host=scram-sha-256", "-E", "UTF8",
                "--locale=C", "--no-sync", "--no-instructions"},
               server->dir_ / "initdb.log", server->drop_root_, server->uid_,
               server->gid_);
  std::filesystem::remove(pwfile, ec);
  if (!initdb.ok()) {
    std::ifstream log(server->dir_ / "initdb.log");
    std::stringstream text;
    text << log.rdbuf();
    return absl::InternalError(
        absl::StrCat(initdb.message(), ":\n", text.str()));
  }
  // The port is free when chosen but another process may take it before
  // the server binds it: try a few.
  absl::Status launched = absl::OkStatus();
  for (int attempt = 0; attempt < 3; ++attempt) {
    absl::StatusOr<int> port = FreePort();
    if (!port.ok()) return port.status();
    server->port_ = *port;
    launched = server->Launch();
    if (launched.ok()) return server;
  }
  return launched;
}

absl::Status PostgresServer::Launch() {
  const auto start = Clock::now();
  absl::StatusOr<pid_t> pid = Spawn(
      {(bin_ / "postgres").string(), "-D", (dir_ / "data").string(), "-c",
       "listen_addresses=127.0.0.1", "-c", absl::StrCat("port=", port_), "-c",
       "unix_socket_directories=", "-c", "fsync=on", "-c",
       "synchronous_commit=on", "-c", "full_page_writes=on",
       // One syncfs() rather than an fsync per file before crash recovery:
       // seconds saved on every restart after Kill.
       "-c", "recovery_init_sync_method=syncfs", "-c", "max_connections=200",
       "-c", "shared_buffers=32MB"},
      dir_ / "server.log", drop_root_, uid_, gid_, /*die_with_parent=*/true);
  if (!pid.ok()) return pid.status();
  pid_ = *pid;
  const std::string ping = Conninfo("postgres");
  while (true) {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return absl::InternalError(absl::StrCat("PostgreSQL exited with status ",
                                              status, " while starting:\n",
                                              LogTail()));
    }
    if (PQping(ping.c_str()) == PQPING_OK) return absl::OkStatus();
    if (Clock::now() - start > std::chrono::seconds(60)) {
      Kill().IgnoreError();
      return absl::InternalError(
          absl::StrCat("PostgreSQL did not start in 60 s:\n", LogTail()));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

PostgresServer::~PostgresServer() {
  // Immediate shutdown (SIGQUIT): no shutdown checkpoint, which with fsync
  // on and a database per test would take seconds, for data about to be
  // removed.
  if (pid_ > 0) {
    ::kill(pid_, SIGQUIT);
    if (WaitExit(pid_, std::chrono::seconds(10))) pid_ = -1;
  }
  Kill().IgnoreError();
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

std::string PostgresServer::Conninfo(const std::string& database) const {
  return absl::StrCat("postgresql://", kUser, ":", password_,
                      "@127.0.0.1:", port_, "/", database);
}

absl::StatusOr<std::string> PostgresServer::CreateDatabase() {
  const std::string name =
      absl::StrCat("test_", ::getpid(), "_", databases_created_++);
  PGconn* conn = PQconnectdb(Conninfo("postgres").c_str());
  auto run = [conn](const std::string& sql) -> absl::Status {
    PGresult* r = PQexec(conn, sql.c_str());
    const bool ok = PQresultStatus(r) == PGRES_COMMAND_OK;
    absl::Status status =
        ok ? absl::OkStatus()
           : absl::InternalError(absl::StrCat(sql, ": ", PQerrorMessage(conn)));
    PQclear(r);
    return status;
  };
  absl::Status status = PQstatus(conn) == CONNECTION_OK
                            ? absl::OkStatus()
                            : absl::InternalError(absl::StrCat(
                                  "cannot connect: ", PQerrorMessage(conn)));
  if (status.ok()) {
    // The name is ours (no user input), so it may be spliced into DDL.
    status = run(absl::StrCat("CREATE DATABASE ", name,
                              " TEMPLATE template0 LOCALE_PROVIDER icu "
                              "ICU_LOCALE 'en-US' LOCALE 'C'"));
    if (!status.ok()) {
      // A server built without ICU.
      status = run(absl::StrCat("CREATE DATABASE ", name));
    }
  }
  PQfinish(conn);
  if (!status.ok()) return status;
  return Conninfo(name);
}

absl::Status PostgresServer::Stop() {
  if (pid_ <= 0) return absl::OkStatus();
  ::kill(pid_, SIGINT);
  if (!WaitExit(pid_, std::chrono::seconds(30))) {
    return absl::DeadlineExceededError(
        absl::StrCat("PostgreSQL did not stop in 30 s:\n", LogTail()));
  }
  pid_ = -1;
  return absl::OkStatus();
}

absl::Status PostgresServer::Kill() {
  if (pid_ <= 0) return absl::OkStatus();
  const std::vector<pid_t> children = ChildrenOf(pid_);
  ::kill(pid_, SIGKILL);
  for (pid_t child : children) ::kill(child, SIGKILL);
  WaitExit(pid_, std::chrono::seconds(10));
  pid_ = -1;
  // The backends are the postmaster's children, reaped by init: wait until
  // they are gone, so that a restart finds no process attached to the old
  // shared memory.
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  for (pid_t child : children) {
    while (Alive(child) && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    if (Alive(child)) {
      return absl::InternalError(
          absl::StrCat("PostgreSQL process ", child, " survived SIGKILL"));
    }
  }
  return absl::OkStatus();
}

absl::Status PostgresServer::Restart() {
  if (absl::Status s = Stop(); !s.ok()) return s;
  return Launch();
}

std::vector<pid_t> PostgresServer::Processes() const {
  if (pid_ <= 0) return {};
  std::vector<pid_t> processes = ChildrenOf(pid_);
  processes.insert(processes.begin(), pid_);
  return processes;
}

bool PostgresServer::IsAlive(pid_t pid) { return Alive(pid); }

std::string PostgresServer::LogTail() const {
  std::ifstream log(dir_ / "server.log");
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(log, line)) lines.push_back(line);
  std::string tail;
  const size_t first = lines.size() > 20 ? lines.size() - 20 : 0;
  for (size_t i = first; i < lines.size(); ++i) {
    absl::StrAppend(&tail, lines[i], "\n");
  }
  return tail;
}

absl::StatusOr<PostgresServer*> SharedPostgresServer() {
  // Destroyed at exit, which stops the server.
  static const absl::StatusOr<std::unique_ptr<PostgresServer>> started =
      PostgresServer::Start();
  if (!started.ok()) return started.status();
  return started->get();
}

}  // namespace transeg::testing
