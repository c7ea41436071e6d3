// File: client/connection.h
//
// How a CLI command reaches a server: --server HOST:PORT dials a remote one;
// without it an EmbeddedServer is started over --data-dir (default
// DefaultDataDir()).
#ifndef TRANSEG_CLIENT_CONNECTION_H_
#define TRANSEG_CLIENT_CONNECTION_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "client/client.h"
#include "client/command_line.h"
#include "client/embedded_server.h"

namespace transeg::client {

struct Connection {
  // Declared first so it is destroyed last, after the client.
  std::unique_ptr<EmbeddedServer> embedded;  // null with --server
  std::unique_ptr<Client> client;
};

// The --server and --data-dir flags every command accepts.
std::vector<FlagSpec> ConnectionFlags();

// Errors: those of EmbeddedServer::Start.
absl::StatusOr<Connection> OpenConnection(const CommandLine& line);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_CONNECTION_H_
