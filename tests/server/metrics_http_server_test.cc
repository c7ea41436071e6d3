#include "server/ops/metrics_http_server.h"

#include <unistd.h>

#include <string>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "prometheus/counter.h"
#include "prometheus/registry.h"
#include "tests/server/server_fixture.h"

namespace transeg::server {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

class MetricsHttpServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    prometheus::BuildCounter()
        .Name("transeg_test_total")
        .Help("A counter of the test.")
        .Register(*registry_)
        .Add({{"kind", "a"}})
        .Increment(3);
    MetricsHttpServer::Options options;
    options.io_timeout = absl::Milliseconds(300);
    absl::StatusOr<std::unique_ptr<MetricsHttpServer>> server =
        MetricsHttpServer::Start("127.0.0.1:0", registry_, options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
  }

  std::shared_ptr<prometheus::Registry> registry_ =
      std::make_shared<prometheus::Registry>();
  std::unique_ptr<MetricsHttpServer> server_;
};

TEST_F(MetricsHttpServerTest, ServesTheRegistryInTextFormat) {
  ASSERT_GT(server_->port(), 0);
  const std::string page = HttpGet(server_->port(), "/metrics");
  EXPECT_THAT(page, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(page, HasSubstr("Content-Type: text/plain; version=0.0.4"));
  EXPECT_THAT(page, HasSubstr("# TYPE transeg_test_total counter"));
  EXPECT_THAT(page, HasSubstr("transeg_test_total{kind=\"a\"} 3"));
  const size_t body = page.find("\r\n\r\n") + 4;
  EXPECT_THAT(page, HasSubstr(absl::StrCat(
                        "Content-Length: ", page.size() - body, "\r\n")));
  // A query string is ignored, as Prometheus' own params are.
  EXPECT_THAT(HttpGet(server_->port(), "/metrics?name[]=x"),
              HasSubstr("transeg_test_total"));
}

TEST_F(MetricsHttpServerTest, AnswersOtherRequestsWithTheirStatus) {
  const int port = server_->port();
  const std::string head = HttpExchange(port, "HEAD /metrics HTTP/1.1\r\n\r\n");
  EXPECT_THAT(head, StartsWith("HTTP/1.1 200 OK"));
  EXPECT_THAT(head, ::testing::Not(HasSubstr("transeg_test_total")));
  EXPECT_THAT(HttpExchange(port, "GET / HTTP/1.1\r\n\r\n"),
              StartsWith("HTTP/1.1 404 Not Found"));
  EXPECT_THAT(HttpExchange(port, "POST /metrics HTTP/1.1\r\n\r\n"),
              StartsWith("HTTP/1.1 405 Method Not Allowed"));
  EXPECT_THAT(HttpExchange(port, "nonsense\r\n\r\n"),
              StartsWith("HTTP/1.1 400 Bad Request"));
  EXPECT_THAT(HttpExchange(port, "GET /metrics HTTP/1.1\r\nX: " +
                                     std::string(20000, 'x') + "\r\n\r\n"),
              StartsWith("HTTP/1.1 431"));
}

TEST_F(MetricsHttpServerTest, AStalledClientDelaysTheNextScrapeOnlyBriefly) {
  // Connects and sends nothing: the server gives up after io_timeout.
  const int port = server_->port();
  const int idle = ConnectLocal(port);
  ASSERT_GE(idle, 0);
  EXPECT_THAT(HttpGet(port, "/metrics"), HasSubstr("transeg_test_total"));
  close(idle);
}

TEST(MetricsHttpServerStartTest, BadAddressesAreRefusedByName) {
  auto registry = std::make_shared<prometheus::Registry>();
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> no_port =
      MetricsHttpServer::Start("127.0.0.1:http", registry);
  EXPECT_EQ(no_port.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(no_port.status().message()),
              HasSubstr("127.0.0.1:http"));
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> first =
      MetricsHttpServer::Start("127.0.0.1:0", registry);
  ASSERT_TRUE(first.ok()) << first.status();
  const std::string taken = absl::StrCat("127.0.0.1:", (*first)->port());
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> second =
      MetricsHttpServer::Start(taken, registry);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(second.status().message()),
              HasSubstr("cannot serve metrics on " + taken));
}

}  // namespace
}  // namespace transeg::server
