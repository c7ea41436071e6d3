// File: client/commands/connection.h
//
// How a CLI command reaches a server: --server HOST:PORT dials a remote one;
// without it an EmbeddedServer is started over --data-dir (default
// DefaultDataDir()) serving the models of --model-dir (default none). With
// --server, --tls-ca turns TLS on (--tls-cert and
// --tls-key add a client certificate for mTLS, --tls-server-name overrides
// the name checked in the server certificate) and --token (or $TRANSEG_TOKEN)
// sends "authorization: Bearer <token>" on every call: over TLS, or over
// local credentials to a unix: server. The embedded mode ignores them.
// docs/security.md.
#ifndef TRANSEG_CLIENT_COMMANDS_CONNECTION_H_
#define TRANSEG_CLIENT_COMMANDS_CONNECTION_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "client/commands/command_line.h"
#include "client/rpc/client.h"
#include "client/rpc/embedded_server.h"

namespace transeg::client {

struct Connection {
  // Declared first so it is destroyed last, after the client.
  std::unique_ptr<EmbeddedServer> embedded;  // null with --server
  std::unique_ptr<Client> client;
};

// The --server, --data-dir, TLS and token flags every command accepts.
std::vector<FlagSpec> ConnectionFlags();

// Errors: those of EmbeddedServer::Start; INVALID_ARGUMENT for --tls-cert
// without --tls-key (or the reverse), a client certificate or server name
// without --tls-ca, a token to a TCP server without --tls-ca (tokens are
// never sent in clear text), or a TLS file that cannot be read (named).
absl::StatusOr<Connection> OpenConnection(const CommandLine& line);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_CONNECTION_H_
