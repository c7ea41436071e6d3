#include "client/commands/connection.h"

#include <cstdlib>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"
#include "grpcpp/security/credentials.h"

namespace transeg::client {
namespace {

// The contents of the PEM file given to --`flag`; INVALID_ARGUMENT naming
// both when it cannot be read.
absl::StatusOr<std::string> ReadPemFlag(const CommandLine& line,
                                        const std::string& flag) {
  const std::string file = line.Get(flag);
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(file);
  if (!bytes.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", flag, " ", file,
                     ": cannot read: ", std::string(bytes.status().message())));
  }
  return bytes;
}

// The channel credentials the TLS and token flags ask for (null:
// plaintext), for the remote `target`.
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> RemoteCredentials(
    const CommandLine& line, const std::string& target) {
  std::string token = line.Get("token");
  if (token.empty()) {
    const char* env = std::getenv("TRANSEG_TOKEN");
    if (env != nullptr) token = env;
  }
  const bool tls = line.Has("tls-ca");
  if (line.Has("tls-cert") != line.Has("tls-key")) {
    return absl::InvalidArgumentError(
        "--tls-cert and --tls-key go together (the client certificate and "
        "its key)");
  }
  if (!tls && (line.Has("tls-cert") || line.Has("tls-server-name"))) {
    return absl::InvalidArgumentError(
        "--tls-cert, --tls-key and --tls-server-name need --tls-ca (the CA "
        "of the server certificate)");
  }

  std::shared_ptr<grpc::ChannelCredentials> channel;
  if (tls) {
    grpc::SslCredentialsOptions ssl;
    TRANSEG_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPemFlag(line, "tls-ca"));
    if (line.Has("tls-cert")) {
      TRANSEG_ASSIGN_OR_RETURN(ssl.pem_cert_chain,
                               ReadPemFlag(line, "tls-cert"));
      TRANSEG_ASSIGN_OR_RETURN(ssl.pem_private_key,
                               ReadPemFlag(line, "tls-key"));
    }
    channel = grpc::SslCredentials(ssl);
  } else if (!token.empty()) {
    // gRPC attaches call credentials only to secure channels; a unix socket
    // is one through local credentials (the server side of this is
    // ServerCredentialsFor in server/ops/auth.h).
    if (!absl::StartsWith(target, "unix:")) {
      return absl::InvalidArgumentError(absl::StrCat(
          "a token (--token or $TRANSEG_TOKEN) to ", target,
          " needs TLS (--tls-ca): tokens are never sent in clear text"));
    }
    channel = grpc::experimental::LocalCredentials(UDS);
  } else {
    return nullptr;
  }
  if (token.empty()) return channel;
  // AccessTokenCredentials sends "authorization: Bearer <token>".
  return grpc::CompositeChannelCredentials(channel,
                                           grpc::AccessTokenCredentials(token));
}

}  // namespace

std::vector<FlagSpec> ConnectionFlags() {
  return {
      {"server", "HOST:PORT",
       "server to talk to (default: an embedded server)"},
      {"data-dir", "DIR",
       "embedded server's store (default: $XDG_DATA_HOME/transeg)"},
      {"model-dir", "DIR",
       "embedded server's model directory, as transeg-server --model_dir "
       "(default: none, builtin only)"},
      {"tls-ca", "FILE",
       "PEM CA of the server certificate; turns TLS on (with --server)"},
      {"tls-cert", "FILE", "PEM client certificate for mTLS (with --tls-key)"},
      {"tls-key", "FILE", "PEM private key of --tls-cert"},
      {"tls-server-name", "NAME",
       "name the server certificate must carry (default: the --server host)"},
      {"token", "TOKEN",
       "bearer token sent on every call (default: $TRANSEG_TOKEN)"},
  };
}

absl::StatusOr<Connection> OpenConnection(const CommandLine& line) {
  Connection connection;
  std::string target = line.Get("server");
  ClientOptions options;
  if (target.empty()) {
    const std::filesystem::path data_dir =
        line.Has("data-dir") ? std::filesystem::path(line.Get("data-dir"))
                             : DefaultDataDir();
    TRANSEG_ASSIGN_OR_RETURN(
        connection.embedded,
        EmbeddedServer::Start(data_dir, line.Get("model-dir")));
    target = connection.embedded->target();
  } else {
    TRANSEG_ASSIGN_OR_RETURN(options.credentials,
                             RemoteCredentials(line, target));
    options.tls_server_name = line.Get("tls-server-name");
  }
  connection.client = Client::Connect(target, options);
  return connection;
}

}  // namespace transeg::client
