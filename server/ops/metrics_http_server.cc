#include "server/ops/metrics_http_server.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "prometheus/text_serializer.h"

namespace transeg::server {
namespace {

struct HostPort {
  std::string host;  // empty: every interface
  std::string port;
};

absl::StatusOr<HostPort> SplitAddress(absl::string_view address) {
  HostPort split;
  if (address.empty()) {
    return absl::InvalidArgumentError("metrics address is empty");
  }
  if (address.front() == '[') {  // [v6]:port
    const size_t close = address.find("]:");
    if (close == absl::string_view::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat("metrics address \"", address, "\" is not [v6]:port"));
    }
    split.host = std::string(address.substr(1, close - 1));
    split.port = std::string(address.substr(close + 2));
  } else if (const size_t colon = address.rfind(':');
             colon == absl::string_view::npos) {
    split.port = std::string(address);
  } else {
    split.host = std::string(address.substr(0, colon));
    split.port = std::string(address.substr(colon + 1));
  }
  int port = 0;
  if (!absl::SimpleAtoi(split.port, &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat(
        "metrics address \"", address, "\" has no port in 0..65535"));
  }
  return split;
}

// Writes all of `bytes`; false when the peer went away or timed out.
bool WriteAll(int fd, absl::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

void Answer(int fd, absl::string_view status, absl::string_view content_type,
            absl::string_view body, bool with_body) {
  WriteAll(fd, absl::StrCat("HTTP/1.1 ", status, "\r\nContent-Type: ",
                            content_type, "\r\nContent-Length: ", body.size(),
                            "\r\nConnection: close\r\n\r\n"));
  if (with_body) WriteAll(fd, body);
}

}  // namespace

absl::StatusOr<std::unique_ptr<MetricsHttpServer>> MetricsHttpServer::Start(
    const std::string& address,
    std::shared_ptr<const prometheus::Registry> registry,
    const Options& options) {
  absl::StatusOr<HostPort> split = SplitAddress(address);
  if (!split.ok()) return split.status();
  addrinfo hints = {};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const int resolved =
      getaddrinfo(split->host.empty() ? nullptr : split->host.c_str(),
                  split->port.c_str(), &hints, &found);
  if (resolved != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "metrics address \"", address, "\": ", gai_strerror(resolved)));
  }
  int fd = -1;
  std::string reason = "no address to listen on";
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) {
      reason = std::strerror(errno);
      continue;
    }
    const int on = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof(on));
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0 || listen(fd, 16) != 0) {
      reason = std::strerror(errno);
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot serve metrics on ", address, ": ", reason));
  }
  sockaddr_storage bound = {};
  socklen_t length = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &length);
  const int port =
      ntohs(bound.ss_family == AF_INET6
                ? reinterpret_cast<const sockaddr_in6*>(&bound)->sin6_port
                : reinterpret_cast<const sockaddr_in*>(&bound)->sin_port);
  int stop[2];
  if (pipe2(stop, O_CLOEXEC) != 0) {
    const std::string error = std::strerror(errno);
    close(fd);
    return absl::InternalError(absl::StrCat("metrics stop pipe: ", error));
  }
  std::unique_ptr<MetricsHttpServer> server(new MetricsHttpServer(
      fd, port, stop[0], stop[1], std::move(registry), options));
  server->thread_ = std::thread([raw = server.get()] { raw->Run(); });
  return server;
}

MetricsHttpServer::MetricsHttpServer(
    int listen_fd, int port, int stop_read_fd, int stop_write_fd,
    std::shared_ptr<const prometheus::Registry> registry,
    const Options& options)
    : listen_fd_(listen_fd),
      port_(port),
      stop_read_fd_(stop_read_fd),
      stop_write_fd_(stop_write_fd),
      registry_(std::move(registry)),
      options_(options) {}

MetricsHttpServer::~MetricsHttpServer() {
  const char stop = 0;
  while (write(stop_write_fd_, &stop, 1) < 0 && errno == EINTR) {
  }
  thread_.join();
  close(listen_fd_);
  close(stop_read_fd_);
  close(stop_write_fd_);
}

void MetricsHttpServer::Run() {
  for (;;) {
    pollfd watched[2] = {{listen_fd_, POLLIN, 0}, {stop_read_fd_, POLLIN, 0}};
    if (poll(watched, 2, -1) < 0) {
      if (errno == EINTR) continue;
      return;
    }
    if (watched[1].revents != 0) return;
    if ((watched[0].revents & POLLIN) == 0) continue;
    const int connection = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (connection < 0) continue;  // the peer gave up, or out of fds
    Serve(connection);
    close(connection);
  }
}

void MetricsHttpServer::Serve(int connection) const {
  timeval timeout = absl::ToTimeval(options_.io_timeout);
  setsockopt(connection, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  setsockopt(connection, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  std::string request;
  char buffer[2048];
  while (request.find("\r\n\r\n") == std::string::npos) {
    if (request.size() > options_.max_request_bytes) {
      Answer(connection, "431 Request Header Fields Too Large", "text/plain",
             "request too large\n", true);
      return;
    }
    const ssize_t n = recv(connection, buffer, sizeof(buffer), 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;  // closed, or no request within the timeout
    request.append(buffer, static_cast<size_t>(n));
  }
  // Request line: METHOD SP target SP HTTP/x.y
  const absl::string_view line(request.data(), request.find("\r\n"));
  const size_t first = line.find(' ');
  const size_t second =
      first == absl::string_view::npos ? first : line.find(' ', first + 1);
  if (second == absl::string_view::npos) {
    Answer(connection, "400 Bad Request", "text/plain", "bad request line\n",
           true);
    return;
  }
  const absl::string_view method = line.substr(0, first);
  absl::string_view path = line.substr(first + 1, second - first - 1);
  path = path.substr(0, path.find('?'));
  const bool head = method == "HEAD";
  if (method != "GET" && !head) {
    Answer(connection, "405 Method Not Allowed", "text/plain",
           "only GET and HEAD\n", true);
    return;
  }
  if (path != "/metrics") {
    Answer(connection, "404 Not Found", "text/plain",
           "the metrics are at /metrics\n", !head);
    return;
  }
  std::ostringstream body;
  prometheus::TextSerializer().Serialize(body, registry_->Collect());
  Answer(connection, "200 OK", "text/plain; version=0.0.4; charset=utf-8",
         body.str(), !head);
}

}  // namespace transeg::server
