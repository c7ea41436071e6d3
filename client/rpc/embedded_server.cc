#include "client/rpc/embedded_server.h"

#include <signal.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

std::atomic<int> g_stop_signal{0};

// As long as a CLI command waits for its calls to end: a frame being
// stored finishes, a long Propagate is cut off.
constexpr absl::Duration kDrainGrace = absl::Seconds(5);

}  // namespace

int StopSignal() { return g_stop_signal.load(); }

std::filesystem::path DefaultDataDir() {
  if (const char* xdg = std::getenv("XDG_DATA_HOME");
      xdg != nullptr && *xdg != '\0') {
    return std::filesystem::path(xdg) / "transeg";
  }
  const char* home = std::getenv("HOME");
  return std::filesystem::path(home != nullptr ? home : ".") /
         ".local/share/transeg";
}

absl::StatusOr<std::unique_ptr<EmbeddedServer>> EmbeddedServer::Start(
    const std::filesystem::path& data_dir,
    const std::filesystem::path& model_dir) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<TempDir> socket_dir,
                           TempDir::Create("transeg-"));
  server::ServerOptions options;
  options.listen_address =
      absl::StrCat("unix:", (socket_dir->path() / "grpc.sock").string());
  options.metrics_address = "";  // a CLI run has no one scraping it
  options.data_dir = data_dir;
  options.model_dir = model_dir;
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<server::Server> server,
                           server::Server::Start(options));
  std::unique_ptr<EmbeddedServer> embedded(
      new EmbeddedServer(std::move(socket_dir), std::move(server)));
  server::Server* const running = embedded->server_.get();
  auto drain = [running](int signal) {
    g_stop_signal.store(signal);
    std::fprintf(stderr, "transeg: signal %d, draining the embedded server\n",
                 signal);
    running->Shutdown(kDrainGrace);
  };
  absl::StatusOr<std::unique_ptr<server::SignalWatcher>> signals =
      server::SignalWatcher::Start({{SIGTERM, drain}, {SIGINT, drain}});
  if (signals.ok()) {
    embedded->signals_ = *std::move(signals);
  } else if (!absl::IsFailedPrecondition(signals.status())) {
    return signals.status();
  }
  return embedded;
}

}  // namespace transeg::client
