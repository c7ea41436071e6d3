// transeg-health: asks a server's grpc.health.v1.Health/Check about one
// service and turns the answer into an exit code, for the container
// HEALTHCHECK (Docker has no gRPC probe) and for Kubernetes exec probes when
// the server runs TLS (kubelet's native gRPC probes speak plaintext only).
//
// Exit codes: 0 SERVING; 1 anything else (NOT_SERVING, unknown service,
// unreachable server, deadline passed, TLS failure), with one line on stderr
// saying which; 2 inconsistent TLS flags or an unreadable TLS file (Abseil
// itself exits 1 on an unknown flag). Docker reads 0 as healthy and 1 as
// unhealthy.
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"

ABSL_FLAG(std::string, addr, "127.0.0.1:50051",
          "Server address host:port or unix:/path");
ABSL_FLAG(std::string, service, "",
          "Service to ask about, e.g. transeg.v1.LabellingService; empty: "
          "the whole server");
ABSL_FLAG(double, timeout_seconds, 3.0,
          "Deadline of the connection plus the Check call");
ABSL_FLAG(std::string, tls_ca, "",
          "PEM file of the CA that signed the server certificate; set: TLS");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM client certificate for mTLS (with --tls_key and --tls_ca)");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert");
ABSL_FLAG(std::string, tls_server_name, "",
          "Name to verify in the server certificate instead of the host of "
          "--addr (probing 127.0.0.1 against a certificate for the DNS name)");

namespace {

constexpr int kServing = 0;
constexpr int kNotServing = 1;
constexpr int kUsage = 2;

// The whole file, or false when it cannot be read.
bool ReadWholeFile(const std::string& path, std::string* contents) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::ostringstream buffer;
  buffer << in.rdbuf();
  *contents = buffer.str();
  return !in.bad();
}

// Reads `path` into *pem when the flag is set; prints and returns false on
// a read failure.
bool ReadPemFlag(const char* flag, const std::string& path, std::string* pem) {
  if (path.empty()) return true;
  if (ReadWholeFile(path, pem)) return true;
  std::fprintf(stderr, "transeg-health: cannot read --%s %s\n", flag,
               path.c_str());
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "transeg-health [--addr HOST:PORT] [--service NAME] [--tls_ca FILE]");
  absl::ParseCommandLine(argc, argv);

  const std::string tls_ca = absl::GetFlag(FLAGS_tls_ca);
  const std::string tls_cert = absl::GetFlag(FLAGS_tls_cert);
  const std::string tls_key = absl::GetFlag(FLAGS_tls_key);
  if (tls_cert.empty() != tls_key.empty() ||
      (!tls_cert.empty() && tls_ca.empty())) {
    std::fprintf(stderr,
                 "transeg-health: --tls_cert and --tls_key go together, and "
                 "need --tls_ca\n");
    return kUsage;
  }
  std::shared_ptr<grpc::ChannelCredentials> credentials =
      grpc::InsecureChannelCredentials();
  grpc::ChannelArguments arguments;
  if (!tls_ca.empty()) {
    grpc::SslCredentialsOptions ssl;
    if (!ReadPemFlag("tls_ca", tls_ca, &ssl.pem_root_certs) ||
        !ReadPemFlag("tls_cert", tls_cert, &ssl.pem_cert_chain) ||
        !ReadPemFlag("tls_key", tls_key, &ssl.pem_private_key)) {
      return kUsage;
    }
    credentials = grpc::SslCredentials(ssl);
    if (const std::string name = absl::GetFlag(FLAGS_tls_server_name);
        !name.empty()) {
      arguments.SetSslTargetNameOverride(name);
    }
  }

  const std::string addr = absl::GetFlag(FLAGS_addr);
  const std::string service = absl::GetFlag(FLAGS_service);
  std::shared_ptr<grpc::Channel> channel =
      grpc::CreateCustomChannel(addr, credentials, arguments);
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  // One deadline covers connecting too: without wait_for_ready a server
  // that is not up yet fails fast with UNAVAILABLE, which is the answer a
  // probe wants.
  context.set_deadline(absl::ToChronoTime(
      absl::Now() + absl::Seconds(absl::GetFlag(FLAGS_timeout_seconds))));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  const std::string subject = service.empty() ? "server" : service;
  if (!status.ok()) {
    std::fprintf(stderr, "transeg-health: %s at %s: %s (gRPC code %d)\n",
                 subject.c_str(), addr.c_str(), status.error_message().c_str(),
                 static_cast<int>(status.error_code()));
    return kNotServing;
  }
  const std::string name =
      grpc::health::v1::HealthCheckResponse::ServingStatus_Name(
          response.status());
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    std::fprintf(stderr, "transeg-health: %s at %s: %s\n", subject.c_str(),
                 addr.c_str(), name.c_str());
    return kNotServing;
  }
  std::printf("%s %s\n", subject.c_str(), name.c_str());
  return kServing;
}
