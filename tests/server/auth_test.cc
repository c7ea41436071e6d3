// Integration test of server/auth: the real server on 127.0.0.1:0 with TLS
// from tests/server/testdata (make_certs.sh), the sample tokens file, every
// RPC of both services called with every role's token, bad tokens, mTLS,
// untrusted CAs, bad configuration, and tokens over a unix socket.
#include "server/ops/auth.h"

#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "gmock/gmock.h"
#include "google/protobuf/descriptor.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/security/auth_context.h"
#include "gtest/gtest.h"
#include "server/ops/telemetry.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

// The plain tokens whose SHA-256 testdata/tokens.json stores (make_certs.sh
// writes both).
constexpr char kRobotToken[] = "robot-token-7";
constexpr char kAnnotatorToken[] = "annotator-token-ann";
constexpr char kCiToken[] = "ci-token-nightly";
constexpr char kAdminToken[] = "admin-token-ops";
constexpr char kRobotAnnotatorToken[] = "robot-annotator-token";

// The specification of issue 7, written out independently of auth.cc's
// table: the roles besides admin that may call each method. Methods not
// listed here are admin-only.
const std::map<std::string, std::set<std::string>>& SpecifiedRoles() {
  static const auto* const spec =
      new std::map<std::string, std::set<std::string>>{
          {"/transeg.v1.LabellingService/UploadSequence", {"robot"}},
          {"/transeg.v1.LabellingService/ListSequences",
           {"robot", "annotator", "ci"}},
          {"/transeg.v1.LabellingService/GetSequence",
           {"robot", "annotator", "ci"}},
          // robot: the resumable upload's stored-frames query (a deviation
          // from the list, docs/security.md).
          {"/transeg.v1.LabellingService/GetFrames", {"robot", "annotator"}},
          {"/transeg.v1.LabellingService/SelectFrames", {"annotator"}},
          {"/transeg.v1.LabellingService/SubmitMasks", {"annotator"}},
          {"/transeg.v1.LabellingService/GetAnnotationStatus",
           {"annotator", "ci"}},
          {"/transeg.v1.SegmentationService/SegmentLive", {"robot"}},
          {"/transeg.v1.SegmentationService/Score", {"ci"}},
          {"/transeg.v1.SegmentationService/Propagate", {"ci"}},
          {"/transeg.v1.SegmentationService/GetSegmentation", {"ci"}},
          {"/transeg.v1.SegmentationService/ListModels",
           {"robot", "annotator", "ci"}},
      };
  return *spec;
}

std::string TestData(const std::string& name) {
  const char* source = std::getenv("TRANSEG_SOURCE_DIR");
  return (std::filesystem::path(source != nullptr ? source : ".") /
          "tests/server/testdata" / name)
      .string();
}

std::string ReadTestData(const std::string& name) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(TestData(name));
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : "";
}

// Every method of both services, from the generated descriptors, so that an
// RPC added to the protos is covered (as admin-only until the spec above
// and auth.cc list it).
std::vector<std::string> AllMethods() {
  // Touching one generated type of each file links its descriptor in.
  const google::protobuf::ServiceDescriptor* services[] = {
      v1::ListSequencesRequest::descriptor()->file()->FindServiceByName(
          "LabellingService"),
      v1::ScoreRequest::descriptor()->file()->FindServiceByName(
          "SegmentationService"),
  };
  std::vector<std::string> methods;
  for (const google::protobuf::ServiceDescriptor* service : services) {
    EXPECT_NE(service, nullptr);
    if (service == nullptr) continue;
    for (int i = 0; i < service->method_count(); ++i) {
      methods.push_back(absl::StrCat("/", service->full_name(), "/",
                                     service->method(i)->name()));
    }
  }
  return methods;
}

// One call of `method` through the generic stub, whatever its kind: one
// empty (default) request message, half-close, drain the replies. Returns
// the final status. `header` is sent as "authorization" unless empty.
grpc::Status CallMethod(const std::shared_ptr<grpc::Channel>& channel,
                        const std::string& method, const std::string& header) {
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(30));
  if (!header.empty()) context.AddMetadata("authorization", header);
  grpc::CompletionQueue queue;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call =
      stub.PrepareCall(&context, method, &queue);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&] { return queue.Next(&tag, &ok) && ok; };
  call->StartCall(nullptr);
  if (step()) {
    grpc::Slice empty("");
    call->Write(grpc::ByteBuffer(&empty, 1), nullptr);
    if (step()) {
      call->WritesDone(nullptr);
      step();
    }
    grpc::ByteBuffer reply;
    do {
      call->Read(&reply, nullptr);
    } while (step());
  }
  grpc::Status status;
  call->Finish(&status, nullptr);
  queue.Next(&tag, &ok);
  queue.Shutdown();
  while (queue.Next(&tag, &ok)) {
  }
  return status;
}

std::string Bearer(const std::string& token) {
  return absl::StrCat("Bearer ", token);
}

std::shared_ptr<grpc::ChannelCredentials> TlsCredentials(
    const std::string& ca, const std::string& client_cert = "",
    const std::string& client_key = "") {
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = ReadTestData(ca);
  if (!client_cert.empty()) {
    ssl.pem_cert_chain = ReadTestData(client_cert);
    ssl.pem_private_key = ReadTestData(client_key);
  }
  return grpc::SslCredentials(ssl);
}

class AuthTest : public ::testing::Test {
 protected:
  // TLS with the test server certificate and the sample tokens, both
  // services, no metrics endpoint.
  ServerOptions SecureOptions() {
    ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = data_dir_.path() / "store";
    options.security.tls_cert_file = TestData("server.pem");
    options.security.tls_key_file = TestData("server.key");
    options.security.auth_config_file = TestData("tokens.json");
    return options;
  }

  void Start(const ServerOptions& options) {
    absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }

  std::shared_ptr<grpc::Channel> Channel(
      std::shared_ptr<grpc::ChannelCredentials> credentials) {
    return grpc::CreateChannel(server_->target(), std::move(credentials));
  }
  std::shared_ptr<grpc::Channel> TrustingChannel() {
    return Channel(TlsCredentials("ca.pem"));
  }

  testing::ScopedTempDir data_dir_;
  std::unique_ptr<Server> server_;
};

TEST_F(AuthTest, EveryRoleOnEveryRpcOfBothServices) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const std::shared_ptr<grpc::Channel> channel = TrustingChannel();
  const std::vector<std::string> methods = AllMethods();
  // 7 LabellingService + 4 SegmentationService RPCs at least.
  ASSERT_GE(methods.size(), 11u);
  const std::pair<std::string, std::string> roles[] = {
      {"robot", kRobotToken},
      {"annotator", kAnnotatorToken},
      {"ci", kCiToken},
      {"admin", kAdminToken}};
  std::map<std::string, int> allowed_calls, denied_calls;  // by role
  for (const std::string& method : methods) {
    const auto spec = SpecifiedRoles().find(method);
    for (const auto& [role, token] : roles) {
      SCOPED_TRACE(absl::StrCat(role, " calls ", method));
      const bool allowed = role == "admin" || (spec != SpecifiedRoles().end() &&
                                               spec->second.count(role) > 0);
      const grpc::Status status = CallMethod(channel, method, Bearer(token));
      if (allowed) {
        ++allowed_calls[role];
        EXPECT_NE(status.error_code(), grpc::StatusCode::UNAUTHENTICATED)
            << status.error_message();
        EXPECT_NE(status.error_code(), grpc::StatusCode::PERMISSION_DENIED)
            << status.error_message();
        // The call reached its handler (not a transport failure).
        EXPECT_NE(status.error_code(), grpc::StatusCode::UNAVAILABLE)
            << status.error_message();
      } else {
        ++denied_calls[role];
        EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED)
            << status.error_message();
      }
    }
  }
  EXPECT_EQ(allowed_calls["admin"], static_cast<int>(methods.size()));
  for (const char* role : {"robot", "annotator", "ci"}) {
    EXPECT_GE(allowed_calls[role], 3) << role;
    EXPECT_GE(denied_calls[role], 3) << role;
  }
}

TEST_F(AuthTest, ATokenWithSeveralRolesGetsTheirUnion) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const std::shared_ptr<grpc::Channel> channel = TrustingChannel();
  const std::string header = Bearer(kRobotAnnotatorToken);
  for (const char* method : {"/transeg.v1.LabellingService/UploadSequence",
                             "/transeg.v1.LabellingService/SubmitMasks",
                             "/transeg.v1.SegmentationService/SegmentLive"}) {
    SCOPED_TRACE(method);
    const grpc::Status status = CallMethod(channel, method, header);
    EXPECT_NE(status.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_NE(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  EXPECT_EQ(CallMethod(channel, "/transeg.v1.SegmentationService/Score", header)
                .error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
}

TEST_F(AuthTest, PermissionDeniedNamesTokenRolesAndMethodButNotTheToken) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const grpc::Status status =
      CallMethod(TrustingChannel(), "/transeg.v1.SegmentationService/Score",
                 Bearer(kRobotAnnotatorToken));
  ASSERT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(status.error_message(),
              AllOf(HasSubstr("robot-annotator"), HasSubstr("robot,annotator"),
                    HasSubstr("/transeg.v1.SegmentationService/Score"),
                    Not(HasSubstr(kRobotAnnotatorToken))));
}

TEST_F(AuthTest, MissingUnknownOrMalformedTokensAreUnauthenticated) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const std::shared_ptr<grpc::Channel> channel = TrustingChannel();
  const std::string method = "/transeg.v1.LabellingService/ListSequences";
  struct Case {
    std::string header;  // empty: none sent
    std::string message;
  };
  const Case cases[] = {
      {"", "missing bearer token"},
      {Bearer("not-a-known-token"), "unknown bearer token"},
      {kCiToken, "malformed"},                          // no scheme
      {absl::StrCat("Basic ", kCiToken), "malformed"},  // another scheme
      {"Bearer ", "malformed"},                         // empty token
      {absl::StrCat("Bearer ", kCiToken, " extra"), "malformed"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(absl::StrCat("authorization: '", c.header, "'"));
    const grpc::Status status = CallMethod(channel, method, c.header);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_THAT(status.error_message(), HasSubstr(c.message));
    EXPECT_THAT(status.error_message(), Not(HasSubstr("not-a-known-token")));
    EXPECT_THAT(status.error_message(), Not(HasSubstr(kCiToken)));
  }
  // The scheme is case-insensitive (RFC 6750 follows RFC 7235 there).
  EXPECT_TRUE(
      CallMethod(channel, method, absl::StrCat("bearer ", kCiToken)).ok());
}

TEST_F(AuthTest, TwoAuthorizationHeadersAreUnauthenticated) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  auto stub = v1::LabellingService::NewStub(TrustingChannel());
  grpc::ClientContext context;
  context.AddMetadata("authorization", Bearer(kCiToken));
  context.AddMetadata("authorization", Bearer(kAdminToken));
  v1::ListSequencesResponse response;
  const grpc::Status status =
      stub->ListSequences(&context, v1::ListSequencesRequest(), &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(status.error_message(), HasSubstr("more than one"));
}

TEST_F(AuthTest, CallCredentialsOfTheGrpcApiAreAccepted) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  auto stub =
      v1::LabellingService::NewStub(Channel(grpc::CompositeChannelCredentials(
          TlsCredentials("ca.pem"), grpc::AccessTokenCredentials(kCiToken))));
  grpc::ClientContext context;
  v1::ListSequencesResponse response;
  const grpc::Status status =
      stub->ListSequences(&context, v1::ListSequencesRequest(), &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST_F(AuthTest, HealthAndReflectionNeedNoToken) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const std::shared_ptr<grpc::Channel> channel = TrustingChannel();
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("transeg.v1.LabellingService");
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = health->Check(&context, request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);

  const grpc::Status reflection = CallMethod(
      channel, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
      "");
  EXPECT_TRUE(reflection.ok()) << reflection.error_message();
}

TEST_F(AuthTest, PlaintextClientsAndUntrustedCasCannotConnect) {
  ASSERT_NO_FATAL_FAILURE(Start(SecureOptions()));
  const std::string method = "/transeg.v1.LabellingService/ListSequences";
  EXPECT_EQ(CallMethod(Channel(TlsCredentials("other_ca.pem")), method,
                       Bearer(kCiToken))
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(CallMethod(Channel(grpc::InsecureChannelCredentials()), method,
                       Bearer(kCiToken))
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
}

TEST_F(AuthTest, MutualTlsRequiresAClientCertificateOfTheClientCa) {
  ServerOptions options = SecureOptions();
  options.security.tls_client_ca_file = TestData("ca.pem");
  ASSERT_NO_FATAL_FAILURE(Start(options));
  const std::string method = "/transeg.v1.LabellingService/ListSequences";
  EXPECT_EQ(
      CallMethod(Channel(TlsCredentials("ca.pem")), method, Bearer(kCiToken))
          .error_code(),
      grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(CallMethod(Channel(TlsCredentials("ca.pem", "other_client.pem",
                                              "other_client.key")),
                       method, Bearer(kCiToken))
                .error_code(),
            grpc::StatusCode::UNAVAILABLE);
  const std::shared_ptr<grpc::Channel> good =
      Channel(TlsCredentials("ca.pem", "client.pem", "client.key"));
  const grpc::Status status = CallMethod(good, method, Bearer(kCiToken));
  EXPECT_TRUE(status.ok()) << status.error_message();
  // mTLS authenticates the connection; the roles still come from the token.
  EXPECT_EQ(CallMethod(good, method, "").error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(AuthTest, MutualTlsWithoutTokensAdmitsEveryCertifiedClient) {
  ServerOptions options = SecureOptions();
  options.security.tls_client_ca_file = TestData("ca.pem");
  options.security.auth_config_file = "";
  ASSERT_NO_FATAL_FAILURE(Start(options));
  const grpc::Status status =
      CallMethod(Channel(TlsCredentials("ca.pem", "client.pem", "client.key")),
                 "/transeg.v1.LabellingService/ListSequences", "");
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST_F(AuthTest, BadTokensFilesStopTheStartNamingFileAndProblem) {
  const std::string valid_sha(64, 'a');
  auto entry = [&](const std::string& name, const std::string& sha,
                   const std::string& roles) {
    return absl::StrCat("{\"name\": \"", name, "\", \"sha256\": \"", sha,
                        "\", \"roles\": ", roles, "}");
  };
  struct Case {
    std::string contents;
    std::string problem;
  };
  const Case cases[] = {
      {"{\"tokens\": [", "not valid JSON"},
      {"[]", "single key \"tokens\""},
      {"{\"tokens\": [], \"extra\": 1}", "single key \"tokens\""},
      {"{\"tokens\": []}", "non-empty array"},
      {"{\"tokens\": [7]}", "tokens[0] is not an object"},
      {absl::StrCat("{\"tokens\": [", entry("", valid_sha, "[\"ci\"]"), "]}"),
       "tokens[0].name"},
      {absl::StrCat("{\"tokens\": [", entry("ci", "abc", "[\"ci\"]"), "]}"),
       "tokens[0] (ci).sha256 must be 64 hex digits"},
      {absl::StrCat("{\"tokens\": [",
                    entry("ci", std::string(64, 'g'), "[\"ci\"]"), "]}"),
       "64 hex digits"},
      {absl::StrCat("{\"tokens\": [", entry("ci", valid_sha, "[]"), "]}"),
       "tokens[0] (ci).roles must be a non-empty array"},
      {absl::StrCat("{\"tokens\": [", entry("ci", valid_sha, "[\"root\"]"),
                    "]}"),
       "\"root\": roles are robot, annotator, ci, admin"},
      {absl::StrCat("{\"tokens\": [", entry("ci", valid_sha, "[\"ci\"]"), ", ",
                    entry("ci", std::string(64, 'b'), "[\"ci\"]"), "]}"),
       "tokens[1] repeats the name \"ci\" of tokens[0]"},
      {absl::StrCat("{\"tokens\": [", entry("ci", valid_sha, "[\"ci\"]"), ", ",
                    entry("ci2", std::string(64, 'A'), "[\"ci\"]"), "]}"),
       "tokens[1] (ci2) has the same sha256"},
      {"{\"tokens\": [{\"name\": \"ci\", \"token\": \"secret\", \"roles\": "
       "[\"ci\"]}]}",
       "unknown key \"token\""},
  };
  int index = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.contents);
    const std::string file =
        (data_dir_.path() / absl::StrCat("tokens", index++, ".json")).string();
    std::ofstream(file) << c.contents;
    ServerOptions options = SecureOptions();
    options.security.auth_config_file = file;
    const absl::StatusOr<std::unique_ptr<Server>> server =
        Server::Start(options);
    ASSERT_FALSE(server.ok());
    EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(server.status().message(), HasSubstr(file));
    EXPECT_THAT(server.status().message(), HasSubstr(c.problem));
  }
  ServerOptions options = SecureOptions();
  options.security.auth_config_file =
      (data_dir_.path() / "absent.json").string();
  const absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(server.status().message(),
              AllOf(HasSubstr("absent.json"), HasSubstr("cannot read")));
}

TEST_F(AuthTest, InconsistentSecurityOptionsStopTheStart) {
  struct Case {
    std::string label;
    ServerOptions options;
    std::string problem;
  };
  std::vector<Case> cases;
  {
    ServerOptions o = SecureOptions();
    o.security.tls_cert_file = "";
    o.security.tls_key_file = "";
    cases.push_back({"tokens over plaintext TCP", o, "need TLS"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_key_file = "";
    cases.push_back({"certificate without key", o, "both a certificate"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_cert_file = "";
    o.security.tls_key_file = "";
    o.security.auth_config_file = "";
    o.security.tls_client_ca_file = TestData("ca.pem");
    cases.push_back({"client CA without TLS", o, "--tls_client_ca"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_key_file = TestData("server.pem");
    cases.push_back(
        {"certificate as key", o, "no unencrypted PEM private key"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_key_file = TestData("client.key");
    cases.push_back({"another certificate's key", o,
                     "client.key is not the key of --tls_cert"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_cert_file = TestData("tokens.json");
    cases.push_back(
        {"JSON as certificate", o, "tokens.json: no PEM certificate"});
  }
  {
    ServerOptions o = SecureOptions();
    o.security.tls_client_ca_file = TestData("absent.pem");
    cases.push_back({"missing client CA", o, "absent.pem: cannot read"});
  }
  for (const Case& c : cases) {
    SCOPED_TRACE(c.label);
    const absl::StatusOr<std::unique_ptr<Server>> server =
        Server::Start(c.options);
    ASSERT_FALSE(server.ok());
    EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(server.status().message(), HasSubstr(c.problem));
  }
}

TEST_F(AuthTest, TokensOverAUnixSocketUseLocalCredentials) {
  ServerOptions options = SecureOptions();
  options.security.tls_cert_file = "";
  options.security.tls_key_file = "";
  options.listen_address =
      absl::StrCat("unix:", (data_dir_.path() / "auth.sock").string());
  ASSERT_NO_FATAL_FAILURE(Start(options));
  const std::shared_ptr<grpc::Channel> channel =
      Channel(grpc::experimental::LocalCredentials(UDS));
  EXPECT_TRUE(CallMethod(channel, "/transeg.v1.LabellingService/ListSequences",
                         Bearer(kRobotToken))
                  .ok());
  EXPECT_EQ(CallMethod(channel, "/transeg.v1.SegmentationService/Score",
                       Bearer(kRobotToken))
                .error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(
      CallMethod(channel, "/transeg.v1.LabellingService/ListSequences", "")
          .error_code(),
      grpc::StatusCode::UNAUTHENTICATED);
}

// An AuthContext holding properties in memory, for calling the processor
// directly.
class MemoryAuthContext : public grpc::AuthContext {
 public:
  bool IsPeerAuthenticated() const override { return false; }
  std::vector<grpc::string_ref> GetPeerIdentity() const override { return {}; }
  std::string GetPeerIdentityPropertyName() const override { return ""; }
  std::vector<grpc::string_ref> FindPropertyValues(
      const std::string& name) const override {
    std::vector<grpc::string_ref> values;
    const auto [first, last] = properties_.equal_range(name);
    for (auto it = first; it != last; ++it) values.emplace_back(it->second);
    return values;
  }
  grpc::AuthPropertyIterator begin() const override { return EndIterator(); }
  grpc::AuthPropertyIterator end() const override { return EndIterator(); }
  void AddProperty(const std::string& key,
                   const grpc::string_ref& value) override {
    properties_.emplace(key, std::string(value.data(), value.size()));
  }
  bool SetPeerIdentityPropertyName(const std::string&) override {
    return false;
  }

 private:
  // AuthPropertyIterator's default (end) constructor is protected.
  struct EndIterator : grpc::AuthPropertyIterator {
    EndIterator() : grpc::AuthPropertyIterator() {}
  };
  std::multimap<std::string, std::string> properties_;
};

// transeg_auth_rejections_total{code=`code`} in `metrics`' registry.
double RejectionCount(const ServerMetrics& metrics, const std::string& code) {
  for (const prometheus::MetricFamily& family : metrics.registry()->Collect()) {
    if (family.name != "transeg_auth_rejections_total") continue;
    for (const prometheus::ClientMetric& metric : family.metric) {
      if (metric.label.size() == 1 && metric.label[0].value == code) {
        return metric.counter.value;
      }
    }
  }
  return 0.0;
}

TEST(BearerTokenProcessorTest, RecordsEachCallerOnceAndConsumesTheHeader) {
  absl::StatusOr<TokenTable> tokens = TokenTable::Load(TestData("tokens.json"));
  ASSERT_TRUE(tokens.ok()) << tokens.status();
  ServerMetrics metrics;
  BearerTokenProcessor processor(*std::move(tokens), &metrics);
  MemoryAuthContext context;
  auto call = [&](const std::string& header,
                  grpc::AuthMetadataProcessor::OutputMetadata* consumed,
                  const std::string& path =
                      "/transeg.v1.LabellingService/ListSequences") {
    grpc::AuthMetadataProcessor::InputMetadata metadata = {
        {":path", path}, {"authorization", header}};
    grpc::AuthMetadataProcessor::OutputMetadata response;
    return processor.Process(metadata, &context, consumed, &response);
  };
  grpc::AuthMetadataProcessor::OutputMetadata consumed;
  ASSERT_TRUE(call(Bearer(kCiToken), &consumed).ok());
  EXPECT_EQ(consumed.count("authorization"), 1u);
  ASSERT_TRUE(call(Bearer(kCiToken), &consumed).ok());
  ASSERT_TRUE(call(Bearer(kRobotToken), &consumed).ok());
  const std::vector<grpc::string_ref> callers =
      context.FindPropertyValues(BearerTokenProcessor::kCallerProperty);
  ASSERT_EQ(callers.size(), 2u);
  EXPECT_EQ(callers[0], "ci-nightly");
  EXPECT_EQ(callers[1], "robot-7");
  // A refused call records nothing.
  grpc::AuthMetadataProcessor::OutputMetadata refused;
  EXPECT_EQ(call(Bearer("nope"), &refused).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(refused.empty());
  EXPECT_EQ(
      context.FindPropertyValues(BearerTokenProcessor::kCallerProperty).size(),
      2u);
  // Refusals are counted by code; admitted calls are not.
  EXPECT_EQ(call(Bearer(kRobotToken), &refused,
                 "/transeg.v1.SegmentationService/Score")
                .error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(RejectionCount(metrics, "UNAUTHENTICATED"), 1.0);
  EXPECT_EQ(RejectionCount(metrics, "PERMISSION_DENIED"), 1.0);
}

TEST(RolesAllowTest, UnlistedMethodsAreAdminOnly) {
  const std::string method = "/transeg.v1.LabellingService/SomethingNew";
  for (Role role : {Role::kRobot, Role::kAnnotator, Role::kCi}) {
    SCOPED_TRACE(std::string(RoleName(role)));
    EXPECT_FALSE(RolesAllow({role}, method));
  }
  EXPECT_TRUE(RolesAllow({Role::kAdmin}, method));
  EXPECT_FALSE(RolesAllow({}, "/transeg.v1.LabellingService/ListSequences"));
}

}  // namespace
}  // namespace transeg::server
