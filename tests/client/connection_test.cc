// The TLS and token flags of client/connection against the real server
// with TLS, mTLS and the sample tokens of tests/server/testdata.
#include "client/commands/connection.h"

#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

using ::testing::HasSubstr;

// A token of tests/server/testdata/tokens.json (role ci).
constexpr char kCiToken[] = "ci-token-nightly";

std::string TestData(const std::string& name) {
  const char* source = std::getenv("TRANSEG_SOURCE_DIR");
  return (std::filesystem::path(source != nullptr ? source : ".") /
          "tests/server/testdata" / name)
      .string();
}

class ConnectionTest : public ::testing::Test {
 protected:
  void TearDown() override { unsetenv("TRANSEG_TOKEN"); }

  // TLS with the test certificate and the sample tokens.
  void Start(bool mutual_tls = false, bool unix_socket = false) {
    server::ServerOptions options;
    options.listen_address =
        unix_socket
            ? absl::StrCat("unix:", (dir_.path() / "client.sock").string())
            : "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = dir_.path() / "store";
    options.enable_segmentation = false;
    options.security.auth_config_file = TestData("tokens.json");
    if (!unix_socket) {
      options.security.tls_cert_file = TestData("server.pem");
      options.security.tls_key_file = TestData("server.key");
    }
    if (mutual_tls) options.security.tls_client_ca_file = TestData("ca.pem");
    absl::StatusOr<std::unique_ptr<server::Server>> server =
        server::Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }

  // OpenConnection on `flags` (after --server TARGET), then ListSequences.
  absl::Status ListWith(const std::vector<std::string>& flags) {
    std::vector<std::string> args = {"--server", server_->target()};
    args.insert(args.end(), flags.begin(), flags.end());
    absl::StatusOr<CommandLine> line =
        CommandLine::Parse(args, ConnectionFlags());
    if (!line.ok()) return line.status();
    absl::StatusOr<Connection> connection = OpenConnection(*line);
    if (!connection.ok()) return connection.status();
    return connection->client->ListSequences().status();
  }

  testing::ScopedTempDir dir_;
  std::unique_ptr<server::Server> server_;
};

TEST_F(ConnectionTest, TlsCaAndTokenFlagsReachASecureServer) {
  ASSERT_NO_FATAL_FAILURE(Start());
  EXPECT_TRUE(
      ListWith({"--tls-ca", TestData("ca.pem"), "--token", kCiToken}).ok());
  EXPECT_EQ(ListWith({"--tls-ca", TestData("ca.pem")}).code(),
            absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(
      ListWith({"--tls-ca", TestData("ca.pem"), "--token", "robot-token-7"})
          .code(),
      absl::StatusCode::kOk);  // robot may list sequences
  EXPECT_EQ(
      ListWith({"--tls-ca", TestData("other_ca.pem"), "--token", kCiToken})
          .code(),
      absl::StatusCode::kUnavailable);
}

TEST_F(ConnectionTest, TokenComesFromTheEnvironmentWithoutTheFlag) {
  ASSERT_NO_FATAL_FAILURE(Start());
  setenv("TRANSEG_TOKEN", kCiToken, 1);
  EXPECT_TRUE(ListWith({"--tls-ca", TestData("ca.pem")}).ok());
  // The flag wins over the environment.
  EXPECT_EQ(
      ListWith({"--tls-ca", TestData("ca.pem"), "--token", "unknown"}).code(),
      absl::StatusCode::kUnauthenticated);
}

TEST_F(ConnectionTest, ServerNameOverridesTheNameChecked) {
  ASSERT_NO_FATAL_FAILURE(Start());
  EXPECT_TRUE(ListWith({"--tls-ca", TestData("ca.pem"), "--token", kCiToken,
                        "--tls-server-name", "localhost"})
                  .ok());
  EXPECT_EQ(ListWith({"--tls-ca", TestData("ca.pem"), "--token", kCiToken,
                      "--tls-server-name", "elsewhere.example"})
                .code(),
            absl::StatusCode::kUnavailable);
}

TEST_F(ConnectionTest, ClientCertificateFlagsSatisfyMutualTls) {
  ASSERT_NO_FATAL_FAILURE(Start(/*mutual_tls=*/true));
  EXPECT_TRUE(ListWith({"--tls-ca", TestData("ca.pem"), "--tls-cert",
                        TestData("client.pem"), "--tls-key",
                        TestData("client.key"), "--token", kCiToken})
                  .ok());
  EXPECT_EQ(
      ListWith({"--tls-ca", TestData("ca.pem"), "--token", kCiToken}).code(),
      absl::StatusCode::kUnavailable);
}

TEST_F(ConnectionTest, TokenOverAUnixSocketUsesLocalCredentials) {
  ASSERT_NO_FATAL_FAILURE(Start(/*mutual_tls=*/false, /*unix_socket=*/true));
  EXPECT_TRUE(ListWith({"--token", kCiToken}).ok());
  EXPECT_EQ(ListWith({"--token", "unknown"}).code(),
            absl::StatusCode::kUnauthenticated);
}

TEST_F(ConnectionTest, InconsistentFlagsAreRefusedBeforeDialling) {
  ASSERT_NO_FATAL_FAILURE(Start());
  struct Case {
    std::vector<std::string> flags;
    std::string problem;
  };
  const Case cases[] = {
      {{"--token", kCiToken}, "needs TLS (--tls-ca)"},
      {{"--tls-ca", TestData("ca.pem"), "--tls-cert", TestData("client.pem")},
       "go together"},
      {{"--tls-cert", TestData("client.pem"), "--tls-key",
        TestData("client.key")},
       "need --tls-ca"},
      {{"--tls-server-name", "localhost"}, "need --tls-ca"},
      {{"--tls-ca", TestData("absent.pem")}, "absent.pem: cannot read"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.problem);
    const absl::Status status = ListWith(c.flags);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(status.message(), HasSubstr(c.problem));
  }
}

}  // namespace
}  // namespace transeg::client
