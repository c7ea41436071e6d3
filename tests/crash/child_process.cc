#include "tests/crash/child_process.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "core/util/status_macros.h"

extern char** environ;

namespace transeg::crash {
namespace {

// posix_spawn with stdout and stderr appended to `log`, in this process's
// environment with the "NAME=value" entries of `environment` set.
absl::StatusOr<pid_t> Spawn(const std::vector<std::string>& argv,
                            const std::filesystem::path& log,
                            const std::vector<std::string>& environment = {}) {
  std::vector<char*> args;
  for (const std::string& arg : argv)
    args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  std::vector<char*> env;
  for (char** entry = environ; *entry != nullptr; ++entry) {
    const absl::string_view name(*entry, std::strcspn(*entry, "="));
    bool replaced = false;
    for (const std::string& set : environment) {
      replaced |= absl::StartsWith(set, absl::StrCat(name, "="));
    }
    if (!replaced) env.push_back(*entry);
  }
  for (const std::string& set : environment) {
    env.push_back(const_cast<char*>(set.c_str()));
  }
  env.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  pid_t pid = 0;
  const int rc =
      posix_spawn(&pid, args[0], &actions, nullptr, args.data(), env.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    return absl::InternalError(absl::StrCat(
        "cannot spawn ", absl::StrJoin(argv, " "), ": ", std::strerror(rc)));
  }
  return pid;
}

int ExitCode(int wait_status) {
  if (WIFEXITED(wait_status)) return WEXITSTATUS(wait_status);
  if (WIFSIGNALED(wait_status)) return 128 + WTERMSIG(wait_status);
  return -1;
}

// Waits up to `timeout` for `pid` to exit: true with its exit code in
// *exit_code (-1 when it cannot be reaped), false while it still runs.
bool WaitWithTimeout(pid_t pid, absl::Duration timeout, int* exit_code) {
  const absl::Time deadline = absl::Now() + timeout;
  while (true) {
    int status = 0;
    const pid_t done = waitpid(pid, &status, WNOHANG);
    if (done == pid) {
      *exit_code = ExitCode(status);
      return true;
    }
    if (done < 0 && errno != EINTR) {
      *exit_code = -1;
      return true;
    }
    if (absl::Now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace

absl::StatusOr<int> RunToCompletion(const std::vector<std::string>& argv,
                                    const std::filesystem::path& log,
                                    absl::Duration timeout) {
  absl::StatusOr<pid_t> pid = Spawn(argv, log);
  if (!pid.ok()) return pid.status();
  int code = 0;
  if (!WaitWithTimeout(*pid, timeout, &code)) {
    kill(*pid, SIGKILL);
    waitpid(*pid, nullptr, 0);
    return absl::DeadlineExceededError(
        absl::StrCat(absl::StrJoin(argv, " "), " ran longer than ",
                     absl::FormatDuration(timeout)));
  }
  return code;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const Options& options) {
  std::error_code ec;
  std::filesystem::remove(options.socket, ec);  // a killed server leaves it
  std::vector<std::string> argv = {
      options.binary.string(),
      absl::StrCat("--listen=unix:", options.socket.string()),
      "--metrics_listen=",
      absl::StrCat("--data_dir=", options.data_dir.string()),
      absl::StrCat("--services=", options.services)};
  argv.insert(argv.end(), options.flags.begin(), options.flags.end());
  absl::StatusOr<pid_t> pid = Spawn(argv, options.log, options.environment);
  if (!pid.ok()) return pid.status();
  std::unique_ptr<ServerProcess> server(
      new ServerProcess(*pid, options.socket));
  client::ClientOptions client_options;
  client_options.unary_timeout = absl::Milliseconds(500);
  const absl::Time deadline = absl::Now() + options.start_timeout;
  while (absl::Now() < deadline) {
    int code = 0;
    if (WaitWithTimeout(server->pid_, absl::ZeroDuration(), &code)) {
      server->pid_ = -1;
      return absl::InternalError(
          absl::StrCat("transeg-server exited with status ", code,
                       " while starting (log: ", options.log.string(), ")"));
    }
    if (std::filesystem::exists(options.socket, ec)) {
      std::unique_ptr<client::Client> probe =
          client::Client::Connect(server->target(), client_options);
      absl::StatusOr<bool> serving = probe->IsServing("");
      if (serving.ok() && *serving) return server;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("transeg-server did not serve within ",
                   absl::FormatDuration(options.start_timeout),
                   " (log: ", options.log.string(), ")"));
}

ServerProcess::~ServerProcess() { Kill(); }

std::string ServerProcess::target() const {
  return absl::StrCat("unix:", socket_.string());
}

void ServerProcess::Kill() {
  if (pid_ <= 0) return;
  kill(pid_, SIGKILL);
  waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

absl::StatusOr<int> ServerProcess::Terminate(absl::Duration timeout) {
  TRANSEG_RETURN_IF_ERROR(Signal(SIGTERM));
  return Wait(timeout);
}

absl::Status ServerProcess::Signal(int signal) {
  if (pid_ <= 0) {
    return absl::FailedPreconditionError("the server is not running");
  }
  kill(pid_, signal);
  return absl::OkStatus();
}

absl::StatusOr<int> ServerProcess::Wait(absl::Duration timeout) {
  if (pid_ <= 0) {
    return absl::FailedPreconditionError("the server is not running");
  }
  int code = 0;
  if (!WaitWithTimeout(pid_, timeout, &code)) {
    Kill();
    return absl::DeadlineExceededError(absl::StrCat(
        "transeg-server did not stop within ", absl::FormatDuration(timeout)));
  }
  pid_ = -1;
  return code;
}

}  // namespace transeg::crash
