#include "server/ops/auth.h"

#include <algorithm>
#include <cctype>
#include <string_view>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/io/file.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"
#include "grpcpp/security/auth_context.h"
#include "nlohmann/json.hpp"
#include "openssl/bio.h"
#include "openssl/err.h"
#include "openssl/pem.h"
#include "openssl/x509.h"

namespace transeg::server {
namespace {

constexpr Role kAllRoles[] = {Role::kRobot, Role::kAnnotator, Role::kCi,
                              Role::kAdmin};

// THE role table: which roles besides admin may call each method. A method
// missing here is admin-only (ExtractFeatures, and any RPC added later until
// someone decides otherwise).
const std::map<std::string, std::vector<Role>, std::less<>>& RoleTable() {
  static const auto* const table =
      new std::map<std::string, std::vector<Role>, std::less<>>{
          {"/transeg.v1.LabellingService/UploadSequence", {Role::kRobot}},
          {"/transeg.v1.LabellingService/ListSequences",
           {Role::kRobot, Role::kAnnotator, Role::kCi}},
          {"/transeg.v1.LabellingService/GetSequence",
           {Role::kRobot, Role::kAnnotator, Role::kCi}},
          // robot too: the CLI's resumable upload first asks GetFrames
          // (metadata_only) which frames are stored and their SHA-256.
          {"/transeg.v1.LabellingService/GetFrames",
           {Role::kRobot, Role::kAnnotator}},
          {"/transeg.v1.LabellingService/SelectFrames", {Role::kAnnotator}},
          {"/transeg.v1.LabellingService/SubmitMasks", {Role::kAnnotator}},
          {"/transeg.v1.LabellingService/GetAnnotationStatus",
           {Role::kAnnotator, Role::kCi}},
          {"/transeg.v1.SegmentationService/SegmentLive", {Role::kRobot}},
          {"/transeg.v1.SegmentationService/Score", {Role::kCi}},
          {"/transeg.v1.SegmentationService/Propagate", {Role::kCi}},
          {"/transeg.v1.SegmentationService/GetSegmentation", {Role::kCi}},
          // Everyone may see which models (and versions) serve; reloading
          // them (ReloadModels) is admin-only, as every unlisted method.
          {"/transeg.v1.SegmentationService/ListModels",
           {Role::kRobot, Role::kAnnotator, Role::kCi}},
      };
  return *table;
}

std::string RoleList(const std::vector<Role>& roles) {
  return absl::StrJoin(roles, ",", [](std::string* out, Role role) {
    absl::StrAppend(out, RoleName(role));
  });
}

absl::Status ConfigError(absl::string_view source, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(
      "auth config ", std::string(source), ": ", std::string(what)));
}

bool IsHex(const std::string& text) {
  return std::all_of(text.begin(), text.end(),
                     [](unsigned char c) { return std::isxdigit(c) != 0; });
}

// One {"name", "sha256", "roles"} entry; `where` is "tokens[i]".
absl::StatusOr<std::pair<std::string, TokenIdentity>> ParseEntry(
    const nlohmann::json& entry, absl::string_view source,
    const std::string& where) {
  if (!entry.is_object()) {
    return ConfigError(source, absl::StrCat(where, " is not an object"));
  }
  for (const auto& [key, value] : entry.items()) {
    if (key != "name" && key != "sha256" && key != "roles") {
      return ConfigError(
          source,
          absl::StrCat(where, " has unknown key \"", key,
                       "\" (allowed: name, sha256, roles; store the token's "
                       "SHA-256, never the token)"));
    }
  }
  const auto name = entry.find("name");
  if (name == entry.end() || !name->is_string() ||
      name->get<std::string>().empty()) {
    return ConfigError(source,
                       absl::StrCat(where, ".name must be a non-empty string"));
  }
  TokenIdentity identity;
  identity.name = name->get<std::string>();
  const std::string named = absl::StrCat(where, " (", identity.name, ")");

  const auto sha = entry.find("sha256");
  if (sha == entry.end() || !sha->is_string() ||
      sha->get<std::string>().size() != 64 || !IsHex(sha->get<std::string>())) {
    return ConfigError(
        source, absl::StrCat(named,
                             ".sha256 must be 64 hex digits (the SHA-256 of "
                             "the token, e.g. `printf %s TOKEN | sha256sum`)"));
  }
  const std::string sha256 = absl::AsciiStrToLower(sha->get<std::string>());

  const auto roles = entry.find("roles");
  if (roles == entry.end() || !roles->is_array() || roles->empty()) {
    return ConfigError(source,
                       absl::StrCat(named, ".roles must be a non-empty array"));
  }
  for (const nlohmann::json& role : *roles) {
    const auto known =
        role.is_string()
            ? std::find_if(std::begin(kAllRoles), std::end(kAllRoles),
                           [&](Role r) {
                             return RoleName(r) ==
                                    absl::string_view(role.get<std::string>());
                           })
            : std::end(kAllRoles);
    if (known == std::end(kAllRoles)) {
      return ConfigError(
          source, absl::StrCat(named, ".roles has ", role.dump(),
                               ": roles are robot, annotator, ci, admin"));
    }
    identity.roles.push_back(*known);
  }
  return std::make_pair(sha256, std::move(identity));
}

// The contents of `file`, given to `option`; INVALID_ARGUMENT naming both
// when it cannot be read.
absl::StatusOr<std::string> ReadOptionFile(absl::string_view option,
                                           const std::string& file) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(file);
  if (!bytes.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(option), " ", file,
                     ": cannot read: ", std::string(bytes.status().message())));
  }
  return bytes;
}

struct BioFree {
  void operator()(BIO* bio) const { BIO_free(bio); }
};
struct X509Free {
  void operator()(X509* cert) const { X509_free(cert); }
};
struct PkeyFree {
  void operator()(EVP_PKEY* key) const { EVP_PKEY_free(key); }
};

std::unique_ptr<BIO, BioFree> MemoryBio(const std::string& bytes) {
  return std::unique_ptr<BIO, BioFree>(
      BIO_new_mem_buf(bytes.data(), static_cast<int>(bytes.size())));
}

// The first PEM certificate of `pem`; INVALID_ARGUMENT naming the option and
// file when there is none.
absl::StatusOr<std::unique_ptr<X509, X509Free>> ParseCertificate(
    absl::string_view option, const std::string& file, const std::string& pem) {
  std::unique_ptr<X509, X509Free> cert(
      PEM_read_bio_X509(MemoryBio(pem).get(), nullptr, nullptr, nullptr));
  ERR_clear_error();
  if (cert == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(option), " ", file,
                     ": no PEM certificate (\"-----BEGIN CERTIFICATE-----\")"));
  }
  return cert;
}

// gRPC itself discovers a bad certificate or key only when the port is
// built, and then fails with a generic error; checking here names the file.
absl::Status CheckCertificateAndKey(const std::string& cert_file,
                                    const std::string& cert_pem,
                                    const std::string& key_file,
                                    const std::string& key_pem) {
  TRANSEG_ASSIGN_OR_RETURN(auto cert,
                           ParseCertificate("--tls_cert", cert_file, cert_pem));
  std::unique_ptr<EVP_PKEY, PkeyFree> key(PEM_read_bio_PrivateKey(
      MemoryBio(key_pem).get(), nullptr, nullptr, nullptr));
  ERR_clear_error();
  if (key == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--tls_key ", key_file,
        ": no unencrypted PEM private key (\"-----BEGIN PRIVATE KEY-----\")"));
  }
  const bool match = X509_check_private_key(cert.get(), key.get()) == 1;
  ERR_clear_error();
  if (!match) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--tls_key ", key_file, " is not the key of --tls_cert ", cert_file));
  }
  return absl::OkStatus();
}

}  // namespace

absl::string_view RoleName(Role role) {
  switch (role) {
    case Role::kRobot:
      return "robot";
    case Role::kAnnotator:
      return "annotator";
    case Role::kCi:
      return "ci";
    case Role::kAdmin:
      return "admin";
  }
  return "unknown";
}

bool IsPublicMethod(absl::string_view method) {
  return absl::StartsWith(method, "/grpc.health.v1.Health/") ||
         absl::StartsWith(method,
                          "/grpc.reflection.v1alpha.ServerReflection/") ||
         absl::StartsWith(method, "/grpc.reflection.v1.ServerReflection/");
}

bool RolesAllow(const std::vector<Role>& roles, absl::string_view method) {
  if (std::find(roles.begin(), roles.end(), Role::kAdmin) != roles.end()) {
    return true;
  }
  const auto& table = RoleTable();
  const auto rule = table.find(method);
  if (rule == table.end()) return false;
  return std::any_of(roles.begin(), roles.end(), [&](Role role) {
    return std::find(rule->second.begin(), rule->second.end(), role) !=
           rule->second.end();
  });
}

absl::StatusOr<TokenTable> TokenTable::Load(const std::filesystem::path& file) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(file);
  if (!bytes.ok()) {
    return ConfigError(
        file.string(),
        absl::StrCat("cannot read: ", std::string(bytes.status().message())));
  }
  return Parse(*bytes, file.string());
}

absl::StatusOr<TokenTable> TokenTable::Parse(absl::string_view json,
                                             absl::string_view source) {
  const nlohmann::json root = nlohmann::json::parse(
      json.begin(), json.end(), /*cb=*/nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return ConfigError(source, "not valid JSON");
  if (!root.is_object() || root.size() != 1 || !root.contains("tokens")) {
    return ConfigError(source,
                       "expected an object with the single key \"tokens\"");
  }
  const nlohmann::json& tokens = root["tokens"];
  if (!tokens.is_array() || tokens.empty()) {
    return ConfigError(source, "\"tokens\" must be a non-empty array");
  }
  TokenTable table;
  std::map<std::string, std::string> names;  // name -> where first seen
  for (size_t i = 0; i < tokens.size(); ++i) {
    const std::string where = absl::StrCat("tokens[", i, "]");
    TRANSEG_ASSIGN_OR_RETURN(auto entry, ParseEntry(tokens[i], source, where));
    auto [name_at, new_name] = names.emplace(entry.second.name, where);
    if (!new_name) {
      return ConfigError(
          source, absl::StrCat(where, " repeats the name \"", entry.second.name,
                               "\" of ", name_at->second));
    }
    if (!table.by_sha256_.emplace(std::move(entry)).second) {
      return ConfigError(
          source, absl::StrCat(where, " (", name_at->first,
                               ") has the same sha256 as another entry"));
    }
  }
  return table;
}

const TokenIdentity* TokenTable::Find(absl::string_view token) const {
  // Looking up by digest: the comparison never touches the token, so its
  // timing tells an attacker nothing about stored tokens.
  const auto it =
      by_sha256_.find(Sha256Hex(std::string_view(token.data(), token.size())));
  return it == by_sha256_.end() ? nullptr : &it->second;
}

BearerTokenProcessor::BearerTokenProcessor(TokenTable tokens,
                                           ServerMetrics* metrics)
    : tokens_(std::move(tokens)), metrics_(metrics) {}

grpc::Status BearerTokenProcessor::Refuse(grpc::StatusCode code,
                                          std::string message) {
  metrics_->AddAuthRejection(code);
  return grpc::Status(code, std::move(message));
}

grpc::Status BearerTokenProcessor::Process(
    const InputMetadata& auth_metadata, grpc::AuthContext* context,
    OutputMetadata* consumed_auth_metadata,
    OutputMetadata* /*response_metadata*/) {
  // gRPC 1.51 hands the processor every header of the call, the ":path"
  // pseudo-header (the full method name) included.
  const auto path = auth_metadata.find(":path");
  const std::string method =
      path == auth_metadata.end()
          ? std::string()
          : std::string(path->second.data(), path->second.size());
  if (IsPublicMethod(method)) return grpc::Status::OK;

  const auto [first, last] = auth_metadata.equal_range("authorization");
  if (first == last) {
    return Refuse(grpc::StatusCode::UNAUTHENTICATED,
                  "missing bearer token: send the header "
                  "\"authorization: Bearer <token>\"");
  }
  if (std::next(first) != last) {
    return Refuse(grpc::StatusCode::UNAUTHENTICATED,
                  "more than one authorization header");
  }
  const absl::string_view header(first->second.data(), first->second.size());
  constexpr absl::string_view kScheme = "bearer ";
  const absl::string_view token = absl::StartsWithIgnoreCase(header, kScheme)
                                      ? header.substr(kScheme.size())
                                      : absl::string_view();
  if (token.empty() ||
      std::any_of(token.begin(), token.end(),
                  [](unsigned char c) { return std::isspace(c) != 0; })) {
    return Refuse(
        grpc::StatusCode::UNAUTHENTICATED,
        "malformed authorization header: expected \"Bearer <token>\"");
  }
  const TokenIdentity* identity = tokens_.Find(token);
  if (identity == nullptr) {
    return Refuse(grpc::StatusCode::UNAUTHENTICATED, "unknown bearer token");
  }
  if (!RolesAllow(identity->roles, method)) {
    return Refuse(
        grpc::StatusCode::PERMISSION_DENIED,
        absl::StrCat("token \"", identity->name, "\" (roles ",
                     RoleList(identity->roles), ") may not call ", method));
  }
  {
    absl::MutexLock lock(&caller_mu_);
    const std::vector<grpc::string_ref> callers =
        context->FindPropertyValues(kCallerProperty);
    if (std::find(callers.begin(), callers.end(), identity->name) ==
        callers.end()) {
      context->AddProperty(kCallerProperty, identity->name);
    }
  }
  consumed_auth_metadata->emplace("authorization", std::string(header));
  return grpc::Status::OK;
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(
    const SecurityOptions& options, const std::string& listen_address,
    ServerMetrics* metrics) {
  const bool tls =
      !options.tls_cert_file.empty() || !options.tls_key_file.empty();
  if (tls && (options.tls_cert_file.empty() || options.tls_key_file.empty())) {
    return absl::InvalidArgumentError(
        "TLS needs both a certificate (--tls_cert) and its key (--tls_key)");
  }
  if (!tls && !options.tls_client_ca_file.empty()) {
    return absl::InvalidArgumentError(
        "a client CA (--tls_client_ca) needs TLS (--tls_cert, --tls_key)");
  }
  std::shared_ptr<BearerTokenProcessor> processor;
  if (!options.auth_config_file.empty()) {
    TRANSEG_ASSIGN_OR_RETURN(TokenTable tokens,
                             TokenTable::Load(options.auth_config_file));
    processor =
        std::make_shared<BearerTokenProcessor>(std::move(tokens), metrics);
  }

  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (tls) {
    grpc::SslServerCredentialsOptions ssl;
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    TRANSEG_ASSIGN_OR_RETURN(
        pair.cert_chain, ReadOptionFile("--tls_cert", options.tls_cert_file));
    TRANSEG_ASSIGN_OR_RETURN(pair.private_key,
                             ReadOptionFile("--tls_key", options.tls_key_file));
    TRANSEG_RETURN_IF_ERROR(
        CheckCertificateAndKey(options.tls_cert_file, pair.cert_chain,
                               options.tls_key_file, pair.private_key));
    ssl.pem_key_cert_pairs.push_back(std::move(pair));
    if (!options.tls_client_ca_file.empty()) {
      TRANSEG_ASSIGN_OR_RETURN(
          ssl.pem_root_certs,
          ReadOptionFile("--tls_client_ca", options.tls_client_ca_file));
      TRANSEG_RETURN_IF_ERROR(ParseCertificate("--tls_client_ca",
                                               options.tls_client_ca_file,
                                               ssl.pem_root_certs)
                                  .status());
      ssl.client_certificate_request =
          GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    credentials = grpc::SslServerCredentials(ssl);
  } else if (processor != nullptr) {
    // A unix socket is reachable only through the file system (its
    // permissions), so tokens may travel over it unencrypted; gRPC's local
    // credentials give it the security connector that runs the processor.
    if (!absl::StartsWith(listen_address, "unix:")) {
      return absl::InvalidArgumentError(absl::StrCat(
          "bearer tokens (--auth_config) on the TCP address ", listen_address,
          " need TLS (--tls_cert, --tls_key): tokens must not travel in "
          "clear text; only a unix: socket may go without"));
    }
    credentials = grpc::experimental::LocalServerCredentials(UDS);
  } else {
    return grpc::InsecureServerCredentials();
  }
  if (processor != nullptr) credentials->SetAuthMetadataProcessor(processor);
  return credentials;
}

}  // namespace transeg::server
