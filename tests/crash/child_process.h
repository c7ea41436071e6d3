// File: tests/crash/child_process.h
//
// Child processes for the crash tests: a `transeg-server` that can be
// SIGKILLed at any moment and restarted over the same data directory, and
// one-shot runs of the `transeg` CLI. Both are started with posix_spawn
// (the test process is multi-threaded: gRPC's threads), with stdout and
// stderr appended to a log file the test prints when something fails.
#ifndef TRANSEG_TESTS_CRASH_CHILD_PROCESS_H_
#define TRANSEG_TESTS_CRASH_CHILD_PROCESS_H_

#include <sys/types.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "client/rpc/client.h"

namespace transeg::crash {

// Runs `argv` (argv[0] a path) to completion with its output appended to
// `log`, and returns its exit status (128 + n when killed by signal n).
// Errors: INTERNAL when it cannot be started; DEADLINE_EXCEEDED (after a
// SIGKILL) when it runs longer than `timeout`.
absl::StatusOr<int> RunToCompletion(const std::vector<std::string>& argv,
                                    const std::filesystem::path& log,
                                    absl::Duration timeout);

// One transeg-server process listening on a unix socket. Not thread-safe.
class ServerProcess {
 public:
  struct Options {
    // The transeg-server binary.
    std::filesystem::path binary;
    // --data_dir.
    std::filesystem::path data_dir;
    // The socket file; the server listens on unix:<socket>.
    std::filesystem::path socket;
    // Where the server's stderr goes (appended).
    std::filesystem::path log;
    // How long Start waits for the health service to say SERVING.
    absl::Duration start_timeout = absl::Seconds(20);
    // --services.
    std::string services = "labelling";
    // More flags, e.g. "--shutdown_grace_seconds=2".
    std::vector<std::string> flags = {};
    // "NAME=value" entries added to (or replacing in) the server's
    // environment, e.g. LD_PRELOAD or LD_LIBRARY_PATH.
    std::vector<std::string> environment = {};
  };

  // Spawns the server (no metrics port) and waits until it serves. Errors:
  // INTERNAL when it cannot be spawned or exits early; DEADLINE_EXCEEDED when
  // it does not serve within start_timeout (it is then killed).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const Options& options);

  // SIGKILLs the server if it still runs.
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // "unix:<socket>", for clients.
  std::string target() const;
  pid_t pid() const { return pid_; }

  // SIGKILL, then reap. Idempotent.
  void Kill();

  // SIGTERM (graceful drain), then Wait(timeout).
  absl::StatusOr<int> Terminate(absl::Duration timeout);

  // Sends `signal` to the server. Errors: FAILED_PRECONDITION when it has
  // already exited.
  absl::Status Signal(int signal);

  // Waits up to `timeout` for the server to exit and returns its exit
  // status (128 + n when killed by signal n). Errors: FAILED_PRECONDITION
  // when it was already reaped; DEADLINE_EXCEEDED (after a SIGKILL) on
  // timeout.
  absl::StatusOr<int> Wait(absl::Duration timeout);

 private:
  ServerProcess(pid_t pid, std::filesystem::path socket)
      : pid_(pid), socket_(std::move(socket)) {}

  pid_t pid_;
  const std::filesystem::path socket_;
};

}  // namespace transeg::crash

#endif  // TRANSEG_TESTS_CRASH_CHILD_PROCESS_H_
