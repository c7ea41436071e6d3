#include "server/ops/signal_watcher.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"

namespace transeg::server {
namespace {

// The pipe's write end while a watcher exists, else -1. A handler may only
// touch lock-free atomics and async-signal-safe calls.
std::atomic<int> g_write_fd{-1};
static_assert(std::atomic<int>::is_always_lock_free);

// Signal 0 is no signal: the destructor writes it to stop the thread.
constexpr unsigned char kStop = 0;

void OnSignal(int signal) {
  const int saved_errno = errno;
  const int fd = g_write_fd.load();
  if (fd >= 0) {
    const unsigned char byte = static_cast<unsigned char>(signal);
    // A full pipe (a flood of signals) drops this one: the pipe is
    // non-blocking, so the handler never waits.
    [[maybe_unused]] const ssize_t written = write(fd, &byte, 1);
  }
  errno = saved_errno;
}

void Restore(const std::map<int, struct sigaction>& previous) {
  for (const auto& [signal, action] : previous) {
    sigaction(signal, &action, nullptr);
  }
}

}  // namespace

absl::StatusOr<std::unique_ptr<SignalWatcher>> SignalWatcher::Start(
    Reactions reactions) {
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) {
    return absl::InternalError(
        absl::StrCat("signal pipe: ", std::strerror(errno)));
  }
  // Only the write end is non-blocking: the thread blocks reading.
  fcntl(fds[1], F_SETFL, fcntl(fds[1], F_GETFL) | O_NONBLOCK);
  int expected = -1;
  if (!g_write_fd.compare_exchange_strong(expected, fds[1])) {
    close(fds[0]);
    close(fds[1]);
    return absl::FailedPreconditionError(
        "a SignalWatcher already watches this process's signals");
  }
  std::map<int, struct sigaction> previous;
  for (const auto& [signal, reaction] : reactions) {
    struct sigaction action = {};
    action.sa_handler = OnSignal;
    action.sa_flags = SA_RESTART;
    sigemptyset(&action.sa_mask);
    struct sigaction old = {};
    if (sigaction(signal, &action, &old) != 0) {
      const int error = errno;
      Restore(previous);
      g_write_fd.store(-1);
      close(fds[0]);
      close(fds[1]);
      return absl::InternalError(absl::StrCat("cannot handle signal ", signal,
                                              ": ", std::strerror(error)));
    }
    previous.emplace(signal, old);
  }
  std::unique_ptr<SignalWatcher> watcher(new SignalWatcher(
      std::move(reactions), fds[0], fds[1], std::move(previous)));
  watcher->thread_ = std::thread([raw = watcher.get()] { raw->Run(); });
  return watcher;
}

SignalWatcher::SignalWatcher(Reactions reactions, int read_fd, int write_fd,
                             std::map<int, struct sigaction> previous)
    : reactions_(std::move(reactions)),
      read_fd_(read_fd),
      write_fd_(write_fd),
      previous_(std::move(previous)) {}

SignalWatcher::~SignalWatcher() {
  Restore(previous_);
  g_write_fd.store(-1);
  // Blocking write: the stop byte must arrive even if signals filled the
  // pipe, and the thread is draining it.
  fcntl(write_fd_, F_SETFL, fcntl(write_fd_, F_GETFL) & ~O_NONBLOCK);
  while (write(write_fd_, &kStop, 1) < 0 && errno == EINTR) {
  }
  thread_.join();
  close(read_fd_);
  close(write_fd_);
}

void SignalWatcher::Run() {
  for (;;) {
    unsigned char byte = kStop;
    const ssize_t got = read(read_fd_, &byte, 1);
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0 || byte == kStop) return;
    const auto reaction = reactions_.find(byte);
    if (reaction != reactions_.end()) reaction->second(byte);
  }
}

}  // namespace transeg::server
