// File: client/rpc/embedded_server.h
//
// The CLI's embedded mode: without --server, the client starts the real
// transeg server in-process, listening on a unix socket in a private
// (mode 0700) temporary directory, and talks to it over gRPC exactly as it
// would to a remote one. While it runs, SIGTERM and SIGINT drain it (calls
// in flight finish or get UNAVAILABLE, stored data stays consistent) instead
// of killing the process mid-write; the command then fails and the CLI
// exits with 128 + the signal (StopSignal).
#ifndef TRANSEG_CLIENT_RPC_EMBEDDED_SERVER_H_
#define TRANSEG_CLIENT_RPC_EMBEDDED_SERVER_H_

#include <filesystem>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/util/temp_dir.h"
#include "server/ops/signal_watcher.h"
#include "server/server.h"

namespace transeg::client {

// $XDG_DATA_HOME/transeg, else ~/.local/share/transeg.
std::filesystem::path DefaultDataDir();

// The signal (SIGTERM, SIGINT) that drained an embedded server of this
// process, or 0 when none did.
int StopSignal();

class EmbeddedServer {
 public:
  // Serves the store in `data_dir` and the models of `model_dir` (none when
  // empty; docs/model-formats.md, "Model directory").
  // Errors: those of server::Server::Start, INTERNAL when the socket
  // directory cannot be made.
  static absl::StatusOr<std::unique_ptr<EmbeddedServer>> Start(
      const std::filesystem::path& data_dir,
      const std::filesystem::path& model_dir = {});
  // Drains the server, then removes the socket directory.
  ~EmbeddedServer() = default;
  EmbeddedServer(const EmbeddedServer&) = delete;
  EmbeddedServer& operator=(const EmbeddedServer&) = delete;

  // The "unix:/..." target to dial.
  std::string target() const { return server_->target(); }

 private:
  EmbeddedServer(std::unique_ptr<TempDir> socket_dir,
                 std::unique_ptr<server::Server> server)
      : socket_dir_(std::move(socket_dir)), server_(std::move(server)) {}
  // Declared first: destroyed after the server has stopped using the socket.
  const std::unique_ptr<TempDir> socket_dir_;
  std::unique_ptr<server::Server> server_;
  // Declared last: its reactions use the server, so it stops first. Null
  // when another embedded server of this process already watches.
  std::unique_ptr<server::SignalWatcher> signals_;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_RPC_EMBEDDED_SERVER_H_
