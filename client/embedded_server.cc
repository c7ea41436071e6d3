#include "client/embedded_server.h"

#include <stdlib.h>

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
  std::string pattern =
      (std::filesystem::temp_directory_path() / "transeg-XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) {
    return absl::InternalError(
        absl::StrCat("cannot create a socket directory like ", pattern));
  }
  const std::filesystem::path socket_dir = pattern;
  server::ServerOptions options;
  options.listen_address =
      absl::StrCat("unix:", (socket_dir / "grpc.sock").string());
  options.metrics_address = "";  // a CLI run has no one scraping it
  options.data_dir = data_dir;
  absl::StatusOr<std::unique_ptr<server::Server>> server =
      server::Server::Start(options);
  if (!server.ok()) {
    std::error_code ec;
    std::filesystem::remove_all(socket_dir, ec);
    return server.status();
  }
  return std::unique_ptr<EmbeddedServer>(
      new EmbeddedServer(socket_dir, std::move(*server)));
}

EmbeddedServer::~EmbeddedServer() {
  server_.reset();  // drains and waits
  std::error_code ec;
  std::filesystem::remove_all(socket_dir_, ec);
}

}  // namespace transeg::client
