// File: server/ops/auth.h
//
// Transport security and caller authorisation of the transeg server: TLS
// with a server certificate, optional mTLS, and bearer tokens with roles.
//
// Tokens come from a JSON file that stores their SHA-256, never the tokens:
//   {"tokens": [{"name": "robot-7", "sha256": "<64 hex>", "roles": ["robot"]}]}
// Roles: robot (upload and live), annotator (picks and masks), ci (score),
// admin (everything). Which role may call which RPC is decided by one table in
// auth.cc; a method absent from it is admin-only, so new RPCs start closed.
// Health checks and reflection need no token (probes). docs/security.md has
// the full picture.
#ifndef TRANSEG_SERVER_OPS_AUTH_H_
#define TRANSEG_SERVER_OPS_AUTH_H_

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "grpcpp/security/auth_metadata_processor.h"
#include "grpcpp/security/server_credentials.h"
#include "server/ops/telemetry.h"

namespace transeg::server {

// What the listening port's security is made of (ServerOptions::security;
// transeg-server's --tls_cert, --tls_key, --tls_client_ca, --auth_config).
struct SecurityOptions {
  // PEM server certificate chain and its private key: both set turns TLS
  // on; both empty: plaintext.
  std::string tls_cert_file;
  std::string tls_key_file;
  // PEM CA of client certificates: when set (TLS required), clients must
  // present a certificate it signed (mTLS).
  std::string tls_client_ca_file;
  // JSON tokens file (names, SHA-256 of the tokens, roles): when set, every
  // RPC but health and reflection needs "authorization: Bearer <token>"
  // with a role that allows it. Needs TLS unless the address is unix:.
  std::string auth_config_file;
};

enum class Role { kRobot, kAnnotator, kCi, kAdmin };

// "robot", "annotator", "ci", "admin".
absl::string_view RoleName(Role role);

// True for the methods every caller may use without a token: the gRPC health
// service and server reflection. `method` is the full name
// "/package.Service/Method".
bool IsPublicMethod(absl::string_view method);

// Whether a caller holding `roles` may call `method` (full name). admin may
// call everything; a method the role table does not list is admin-only.
bool RolesAllow(const std::vector<Role>& roles, absl::string_view method);

// One entry of the tokens file.
struct TokenIdentity {
  // Who holds the token, e.g. "robot-7"; shown in errors and recorded as the
  // caller. Never the token itself.
  std::string name;
  std::vector<Role> roles;
};

// The tokens of an auth config file, keyed by their SHA-256. Immutable after
// construction; thread-safe.
class TokenTable {
 public:
  // Reads and validates the file: a JSON object whose only key "tokens" is a
  // non-empty array of {"name", "sha256", "roles"} objects (no other keys),
  // names and hashes unique, sha256 64 hex digits, roles non-empty and known.
  // Errors: INVALID_ARGUMENT naming the file and what is wrong (unreadable
  // file included).
  static absl::StatusOr<TokenTable> Load(const std::filesystem::path& file);
  // The same rules on the file's contents; `source` names it in errors.
  static absl::StatusOr<TokenTable> Parse(absl::string_view json,
                                          absl::string_view source);

  // The identity of `token` (the plain token as sent), or nullptr when no
  // entry has its hash. The pointer lives as long as the table.
  const TokenIdentity* Find(absl::string_view token) const;

 private:
  TokenTable() = default;
  std::map<std::string, TokenIdentity> by_sha256_;
};

// The AuthMetadataProcessor that enforces the tokens and the role table on
// every call of a secure listening port (TLS or local unix-socket
// credentials). It sees the method through the ":path" pseudo-header.
// Outcomes: public methods pass without a token; a missing, malformed
// ("authorization: Bearer <token>" expected) or unknown token is
// UNAUTHENTICATED (the message never repeats the token); a known token whose
// roles do not allow the method is PERMISSION_DENIED naming the token's name,
// its roles and the method. On success the "authorization" header is consumed
// (handlers never see the secret) and the token's name is added to the
// connection's AuthContext as kCallerProperty. Refusals are counted in
// ServerMetrics::AddAuthRejection (they never reach the RPC interceptor).
// Thread-safe: gRPC calls Process concurrently.
class BearerTokenProcessor : public grpc::AuthMetadataProcessor {
 public:
  // The AuthContext property holding the names of the tokens authenticated
  // on the connection. gRPC keeps one AuthContext per connection, so this is
  // the caller for a client that uses one token per channel (as the transeg
  // client does); a connection carrying several tokens lists each name once.
  static constexpr char kCallerProperty[] = "transeg_caller";

  // `metrics` must outlive the processor.
  BearerTokenProcessor(TokenTable tokens, ServerMetrics* metrics);

  // Hashing one token is microseconds: run inline on gRPC's thread.
  bool IsBlocking() const override { return false; }

  grpc::Status Process(const InputMetadata& auth_metadata,
                       grpc::AuthContext* context,
                       OutputMetadata* consumed_auth_metadata,
                       OutputMetadata* response_metadata) override;

 private:
  // The refusal, counted.
  grpc::Status Refuse(grpc::StatusCode code, std::string message);

  const TokenTable tokens_;
  ServerMetrics* const metrics_;
  // Serialises the check-then-add of kCallerProperty on shared contexts.
  absl::Mutex caller_mu_;
};

// The credentials of the port listening on `listen_address` that `options`
// ask for:
//   - no TLS files, no auth config: insecure;
//   - tls_cert_file + tls_key_file: TLS; with tls_client_ca_file also client
//     certificates required and verified against that CA (mTLS);
//   - auth_config_file: the BearerTokenProcessor attached, over TLS, or over
//     local credentials when the listen address is a unix: socket.
// Errors: INVALID_ARGUMENT naming the option or file when only one of
// cert/key is set, a client CA is set without TLS, a file is unreadable, the
// certificate or client CA holds no PEM certificate, the key file no
// unencrypted PEM private key or not the certificate's, the auth config is bad
// (TokenTable::Load), or tokens are configured on a TCP address without TLS
// (bearer tokens must not travel in clear text).
// `metrics` (which must outlive the credentials) counts refused calls.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(
    const SecurityOptions& options, const std::string& listen_address,
    ServerMetrics* metrics);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_OPS_AUTH_H_
