#include "client/connection.h"

#include "core/util/status_macros.h"

namespace transeg::client {

std::vector<FlagSpec> ConnectionFlags() {
  return {
      {"server", "HOST:PORT",
       "server to talk to (default: an embedded server)"},
      {"data-dir", "DIR",
       "embedded server's store (default: $XDG_DATA_HOME/transeg)"},
  };
}

absl::StatusOr<Connection> OpenConnection(const CommandLine& line) {
  Connection connection;
  std::string target = line.Get("server");
  if (target.empty()) {
    const std::filesystem::path data_dir =
        line.Has("data-dir") ? std::filesystem::path(line.Get("data-dir"))
                             : DefaultDataDir();
    TRANSEG_ASSIGN_OR_RETURN(connection.embedded,
                             EmbeddedServer::Start(data_dir));
    target = connection.embedded->target();
  }
  connection.client = Client::Connect(target);
  return connection;
}

}  // namespace transeg::client
