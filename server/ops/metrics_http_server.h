// File: server/ops/metrics_http_server.h
//
// The Prometheus endpoint: a small HTTP/1.1 server that answers
// GET /metrics with the text exposition format (0.0.4) of one registry, on
// one thread of its own with the default (8 MiB) stack.
//
// It replaces prometheus-cpp-pull's Exposer. Debian's libcivetweb, which
// that Exposer runs on, starts its workers with a 100 KiB stack compiled in
// (USE_STACK_SIZE=102400), and glibc carves each thread's static TLS out of
// that stack. OpenBLAS-pthread alone has 60 KiB of TLS, and it is in every
// transeg process once Debian's numpy, scipy or torch made it libblas.so.3
// (OpenCV links libblas): what was left overflowed in the middle of a
// scrape (mg_printf of the Content-Length), and the server died.
//
// Scrapes are served one at a time, each bounded by Options::io_timeout,
// so a client that stalls delays the next scrape by at most that; the
// answer closes the connection (Prometheus opens one per scrape anyway).
#ifndef TRANSEG_SERVER_OPS_METRICS_HTTP_SERVER_H_
#define TRANSEG_SERVER_OPS_METRICS_HTTP_SERVER_H_

#include <cstddef>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "prometheus/registry.h"

namespace transeg::server {

class MetricsHttpServer {
 public:
  struct Options {
    // How long one connection may take to send its request and read the
    // answer.
    absl::Duration io_timeout = absl::Seconds(5);
    // The longest request (line and headers) read; longer ones get 431.
    size_t max_request_bytes = 8192;
  };

  // Listens on `address`: "host:port" ("0.0.0.0:9464", "127.0.0.1:0"),
  // "[v6]:port", or a bare port for every interface; port 0 picks a free
  // one. Serves `registry` at /metrics (GET and HEAD); other paths are 404
  // and other methods 405.
  // Errors: INVALID_ARGUMENT for an address it cannot parse or resolve,
  // UNAVAILABLE naming the address and the reason when it cannot listen.
  static absl::StatusOr<std::unique_ptr<MetricsHttpServer>> Start(
      const std::string& address,
      std::shared_ptr<const prometheus::Registry> registry,
      const Options& options);
  static absl::StatusOr<std::unique_ptr<MetricsHttpServer>> Start(
      const std::string& address,
      std::shared_ptr<const prometheus::Registry> registry) {
    return Start(address, std::move(registry), Options());
  }

  // Stops listening, lets the scrape being answered finish (at most
  // io_timeout) and joins the thread.
  ~MetricsHttpServer();
  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  // The port as bound.
  int port() const { return port_; }

 private:
  MetricsHttpServer(int listen_fd, int port, int stop_read_fd,
                    int stop_write_fd,
                    std::shared_ptr<const prometheus::Registry> registry,
                    const Options& options);
  void Run();
  void Serve(int connection) const;

  const int listen_fd_;
  const int port_;
  const int stop_read_fd_;
  const int stop_write_fd_;
  const std::shared_ptr<const prometheus::Registry> registry_;
  const Options options_;
  std::thread thread_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_OPS_METRICS_HTTP_SERVER_H_
