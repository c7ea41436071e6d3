#include "client/embedded_server.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::client {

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
    const std::filesystem::path& data_dir) {
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<TempDir> socket_dir,
                           TempDir::Create("transeg-"));
  server::ServerOptions options;
  options.listen_address =
      absl::StrCat("unix:", (socket_dir->path() / "grpc.sock").string());
  options.metrics_address = "";  // a CLI run has no one scraping it
  options.data_dir = data_dir;
  TRANSEG_ASSIGN_OR_RETURN(std::unique_ptr<server::Server> server,
                           server::Server::Start(options));
  return std::unique_ptr<EmbeddedServer>(
      new EmbeddedServer(std::move(socket_dir), std::move(server)));
}

}  // namespace transeg::client
