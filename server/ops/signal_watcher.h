// File: server/ops/signal_watcher.h
//
// Turns process signals into calls on one ordinary thread, whichever thread
// the kernel delivers them to. Blocking the signals with pthread_sigmask
// and taking them with sigwait is not enough: libraries start threads in
// their constructors before main runs (OpenBLAS-pthread does, once Debian's
// numpy or torch has made it libblas.so.3), those threads keep the signals
// unblocked, and the kernel hands a process-directed SIGTERM to one of them
// with its default action: the process dies without draining. Here every
// watched signal gets a handler that only writes the signal number to a
// pipe (async-signal-safe); the watcher thread reads the pipe and calls the
// handler for it, so the reaction runs the same whatever thread took the
// signal.
#ifndef TRANSEG_SERVER_OPS_SIGNAL_WATCHER_H_
#define TRANSEG_SERVER_OPS_SIGNAL_WATCHER_H_

#include <signal.h>

#include <functional>
#include <map>
#include <memory>
#include <thread>

#include "absl/status/statusor.h"

namespace transeg::server {

class SignalWatcher {
 public:
  // What to do for each watched signal (SIGTERM, SIGINT, SIGHUP, ...). Runs
  // on the watcher thread, one call at a time, in the order the signals
  // arrived; it may block (a drain does).
  using Reactions = std::map<int, std::function<void(int signal)>>;

  // Installs a handler for every signal of `reactions` and starts the
  // watcher thread. At most one SignalWatcher exists at a time.
  // Errors: FAILED_PRECONDITION when another one exists, INTERNAL when the
  // pipe or a handler cannot be set up (nothing is left installed).
  static absl::StatusOr<std::unique_ptr<SignalWatcher>> Start(
      Reactions reactions);

  // Stops the watcher thread (after the reaction running, if any) and puts
  // back the dispositions the signals had before Start.
  ~SignalWatcher();
  SignalWatcher(const SignalWatcher&) = delete;
  SignalWatcher& operator=(const SignalWatcher&) = delete;

 private:
  SignalWatcher(Reactions reactions, int read_fd, int write_fd,
                std::map<int, struct sigaction> previous);
  void Run();

  const Reactions reactions_;
  const int read_fd_;
  const int write_fd_;
  const std::map<int, struct sigaction> previous_;
  std::thread thread_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_OPS_SIGNAL_WATCHER_H_
