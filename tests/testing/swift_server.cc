#include "tests/testing/swift_server.h"

#include <arpa/inet.h>
#include <curl/curl.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <pwd.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "core/util/sha256.h"

namespace transeg::testing {
namespace {

using std::chrono::steady_clock;

// Debian 12's interpreter and Swift. The distribution's python3 is named
// by path: a PATH python (pyenv, a virtualenv) would not see python3-swift.
constexpr char kPython[] = "/usr/bin/python3";
constexpr char kSwiftS3api[] =
    "/usr/lib/python3/dist-packages/swift/common/middleware/s3api/s3api.py";
constexpr char kMemcached[] = "/usr/bin/memcached";

constexpr auto kStartTimeout = std::chrono::seconds(30);
constexpr auto kStopTimeout = std::chrono::seconds(5);
constexpr auto kPollInterval = std::chrono::milliseconds(50);
constexpr int kStartAttempts = 3;

// Starts Swift's four servers, each in a process of its own forked from
// this one once the modules they share are imported: Swift's own pre-fork
// model (workers > 0), and a quarter of the CPU of four interpreters each
// importing Swift (1 s of CPU apiece, which a busy 2-core CI stretches to
// 10 s). Also builds the rings on the first start: one device (d1) on
// 127.0.0.1 each, one replica, 2^6 partitions, as swift-ring-builder's
// create/add/rebalance would (nine more interpreters).
//
// swift.conf is this directory's: Swift reads /etc/swift/swift.conf from a
// path compiled into swift.common.utils, replaced here before any module
// reads it, so the test server neither needs nor reads the machine's Swift
// configuration. verbose=True logs to stderr, each server's own log file.
//
// SIGTERM stops the servers and then this process. When a server ends on
// its own, the others are killed and this process exits 1, naming it.
// Every server dies with this process (PR_SET_PDEATHSIG).
constexpr char kLaunchScript[] = R"(import ctypes, os, signal, sys
etc, log_dir = sys.argv[1], sys.argv[2]
ring_ports = dict(zip(('account', 'container', 'object'), sys.argv[3:6]))

from swift.common import utils
utils.SWIFT_CONF_FILE = os.path.join(etc, 'swift.conf')
from swift.common.ring import RingBuilder
from swift.common.wsgi import run_wsgi

for kind, port in ring_ports.items():
    path = os.path.join(etc, kind + '.ring.gz')
    if not os.path.exists(path):
        builder = RingBuilder(6, 1, 1)
        builder.add_dev({'id': 0, 'region': 1, 'zone': 1, 'ip': '127.0.0.1',
                         'port': int(port), 'device': 'd1', 'weight': 1.0})
        builder.rebalance()
        builder.get_ring().save(path)

# What run_wsgi does before it loads an app, then the apps' modules.
utils.eventlet_monkey_patch()
import swift.account.server, swift.container.server, swift.obj.server
import swift.proxy.server, swift.common.middleware.s3api.s3api
import swift.common.middleware.tempauth, swift.common.middleware.memcache

libc = ctypes.CDLL(None)
PR_SET_PDEATHSIG = 1
launcher = os.getpid()
servers = {}
for name in ('account-server', 'container-server', 'object-server',
             'proxy-server'):
    pid = os.fork()
    if pid == 0:
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != launcher:
            os._exit(1)
        log = os.open(os.path.join(log_dir, name + '.log'),
                      os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        os._exit(run_wsgi(os.path.join(etc, name + '.conf'), name,
                          verbose=True) or 0)
    servers[pid] = name

stopping = False
def stop(signum, frame):
    global stopping
    stopping = True
    for pid in servers:
        os.kill(pid, signal.SIGTERM)
signal.signal(signal.SIGTERM, stop)

failed = False
while servers:
    pid, status = os.wait()
    name = servers.pop(pid)
    if not stopping:
        print('%s ended (wait status %d); killing the others' % (name, status),
              flush=True)
        failed = stopping = True
        for other in servers:
            os.kill(other, signal.SIGKILL)
sys.exit(1 if failed else 0)
)";

// Ports of the five listeners, in this order.
enum PortIndex { kProxy, kAccount, kContainer, kObject, kMemcache, kNumPorts };

std::string CurrentUserName() {
  const passwd* entry = ::getpwuid(::geteuid());
  return entry != nullptr ? entry->pw_name : "root";
}

absl::Status WriteTextFile(const std::filesystem::path& path,
                           const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out)
    return absl::InternalError(absl::StrCat("cannot write ", path.string()));
  return absl::OkStatus();
}

// `count` distinct ports free on 127.0.0.1 now: all are bound at once
// (so they differ), then released for the servers to bind. Another
// process may take one in between; Start retries then.
absl::StatusOr<std::vector<int>> PickFreePorts(int count) {
  std::vector<int> fds;
  std::vector<int> ports;
  absl::Status status;
  for (int i = 0; i < count && status.ok(); ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    address.sin_port = 0;
    socklen_t length = sizeof(address);
    if (fd < 0 ||
        ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) !=
            0 ||
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) !=
            0) {
      status = absl::InternalError(
          absl::StrCat("cannot find a free port: ", std::strerror(errno)));
    } else {
      ports.push_back(ntohs(address.sin_port));
    }
    if (fd >= 0) fds.push_back(fd);
  }
  for (int fd : fds) ::close(fd);
  if (!status.ok()) return status;
  return ports;
}

// Starts `argv` in a process group of its own (so that one kill reaches
// everything it may fork), with stdin from /dev/null, stdout and stderr
// appended to `log`, a minimal environment (no PYTHONPATH or virtualenv of
// the caller's leaks in) and no other file descriptor of the test.
absl::StatusOr<pid_t> Spawn(const std::vector<std::string>& argv,
                            const std::filesystem::path& log,
                            const std::filesystem::path& home) {
  // Everything the child touches is prepared before fork: between fork and
  // exec only async-signal-safe calls are allowed (the test is threaded).
  std::vector<char*> args;
  for (const std::string& arg : argv)
    args.push_back(const_cast<char*>(arg.c_str()));
  args.push_back(nullptr);
  const std::string home_var = absl::StrCat("HOME=", home.string());
  std::vector<char*> env = {
      const_cast<char*>("PATH=/usr/sbin:/usr/bin:/sbin:/bin"),
      const_cast<char*>("LANG=C.UTF-8"),
      // Eventlet's green DNS is a third of Swift's start-up time and has
      // nothing to resolve here (every address is an IP).
      const_cast<char*>("EVENTLET_NO_GREENDNS=yes"),
      const_cast<char*>(home_var.c_str()), nullptr};
  const int log_fd =
      ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (log_fd < 0 || null_fd < 0) {
    const std::string reason = std::strerror(errno);
    if (log_fd >= 0) ::close(log_fd);
    if (null_fd >= 0) ::close(null_fd);
    return absl::InternalError(
        absl::StrCat("cannot open ", log.string(), ": ", reason));
  }
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setpgid(0, 0);
    // Dies with the test process, however that ends.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);  // the test died before prctl
    ::dup2(null_fd, STDIN_FILENO);
    ::dup2(log_fd, STDOUT_FILENO);
    ::dup2(log_fd, STDERR_FILENO);
    ::close_range(3, ~0U, 0);
    ::execve(args[0], args.data(), env.data());
    ::_exit(127);
  }
  const int fork_errno = errno;
  ::close(log_fd);
  ::close(null_fd);
  if (pid < 0) {
    return absl::InternalError(
        absl::StrCat("fork for ", argv[0], ": ", std::strerror(fork_errno)));
  }
  // Set on both sides, so no kill(-pid) can come before the group exists.
  ::setpgid(pid, pid);
  return pid;
}

// Waits for `pid` and returns how it ended ("exit status 1", "signal 9").
std::string Reap(pid_t pid, int options, bool* done) {
  int status = 0;
  pid_t result;
  do {
    result = ::waitpid(pid, &status, options);
  } while (result < 0 && errno == EINTR);
  *done = result == pid || (result < 0 && errno == ECHILD);
  if (result != pid) return "gone";
  if (WIFEXITED(status))
    return absl::StrCat("exit status ", WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return absl::StrCat("signal ", WTERMSIG(status));
  return "stopped";
}

// True when something accepts connections on 127.0.0.1:`port` and, if
// `http`, answers GET /healthcheck with 200.
bool Answers(int port, bool http) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  timeval timeout{1, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = htons(static_cast<uint16_t>(port));
  bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&address),
                      sizeof(address)) == 0;
  if (ok && http) {
    constexpr char kRequest[] =
        "GET /healthcheck HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
    char reply[64] = {0};
    ok = ::send(fd, kRequest, sizeof(kRequest) - 1, MSG_NOSIGNAL) ==
             static_cast<ssize_t>(sizeof(kRequest) - 1) &&
         ::recv(fd, reply, sizeof(reply) - 1, MSG_WAITALL) >= 12 &&
         absl::string_view(reply).substr(8, 4) == " 200";
  }
  ::close(fd);
  return ok;
}

std::string Tail(const std::filesystem::path& path, int lines) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "(no log)\n";
  std::stringstream text;
  text << in.rdbuf();
  std::vector<std::string> all = absl::StrSplit(text.str(), '\n');
  if (!all.empty() && all.back().empty()) all.pop_back();
  const size_t first =
      all.size() > static_cast<size_t>(lines) ? all.size() - lines : 0;
  std::string tail;
  for (size_t i = first; i < all.size(); ++i)
    absl::StrAppend(&tail, all[i], "\n");
  return tail;
}

}  // namespace

std::string SwiftServer::MissingPrerequisite() {
  std::error_code ec;
  if (!std::filesystem::exists(kPython, ec) ||
      !std::filesystem::exists(kSwiftS3api, ec)) {
    return "OpenStack Swift is not installed (Debian package python3-swift; "
           "deploy/install-deps.sh installs it)";
  }
  if (!std::filesystem::exists(kMemcached, ec)) {
    return "memcached is not installed (Debian package memcached; "
           "deploy/install-deps.sh installs it)";
  }
  return "";
}

SwiftServer::SwiftServer(std::filesystem::path dir,
                         const std::vector<int>& ports)
    : dir_(std::move(dir)),
      endpoint_(absl::StrCat("http://127.0.0.1:", ports[kProxy])) {
  listeners_ = {{"proxy-server", ports[kProxy], true},
                {"account-server", ports[kAccount], true},
                {"container-server", ports[kContainer], true},
                {"object-server", ports[kObject], true},
                {"memcached", ports[kMemcache], false}};
  // memcached first: the proxy connects to it on its first request.
  // -U 0: no UDP; -u: memcached refuses to run as root without it.
  processes_ = {
      {"memcached",
       {kMemcached, "-l", "127.0.0.1", "-p", absl::StrCat(ports[kMemcache]),
        "-U", "0", "-m", "16", "-u", CurrentUserName()}},
      {"swift",
       {kPython, (dir_ / "etc" / "launch_swift.py").string(),
        (dir_ / "etc").string(), (dir_ / "log").string(),
        absl::StrCat(ports[kAccount]), absl::StrCat(ports[kContainer]),
        absl::StrCat(ports[kObject])}}};
}

SwiftServer::~SwiftServer() { Kill(); }

absl::Status SwiftServer::WriteFiles() const {
  const std::filesystem::path etc = dir_ / "etc";
  std::error_code ec;
  for (const auto& sub : {etc, dir_ / "srv" / "d1", dir_ / "log"}) {
    std::filesystem::create_directories(sub, ec);
    if (ec) {
      return absl::InternalError(
          absl::StrCat("cannot create ", sub.string(), ": ", ec.message()));
    }
  }
  // workers = 0: each server serves in its own process, no pre-forked
  // workers. mount_check = false: the device is a plain directory.
  // bind_timeout: a taken port fails in 3 s rather than Swift's 30.
  // fallocate_reserve = 0: a nearly full build disk must not turn every PUT
  // into a 507.
  const std::string defaults = absl::StrCat(
      "[DEFAULT]\nbind_ip = 127.0.0.1\nworkers = 0\nuser = ", CurrentUserName(),
      "\nswift_dir = ", etc.string(), "\ndevices = ", (dir_ / "srv").string(),
      "\nmount_check = false\nbind_timeout = 3\nfallocate_reserve = 0\n"
      "log_level = INFO\n");
  for (const Listener& server : listeners_) {
    if (server.name == "memcached") continue;
    const std::string kind = server.name.substr(0, server.name.find('-'));
    std::string conf =
        absl::StrCat(defaults, "bind_port = ", server.port, "\n\n");
    if (kind == "proxy") {
      // The pipeline s3api documents for tempauth; copy, dlo and
      // versioned_writes are the ones the proxy would insert itself.
      absl::StrAppend(
          &conf,
          "[pipeline:main]\npipeline = catch_errors gatekeeper healthcheck "
          "proxy-logging cache listing_formats s3api tempauth copy dlo "
          "versioned_writes proxy-logging proxy-server\n\n"
          "[app:proxy-server]\nuse = egg:swift#proxy\n"
          "allow_account_management = true\naccount_autocreate = true\n\n"
          "[filter:s3api]\nuse = egg:swift#s3api\nlocation = ",
          kRegion,
          "\n# No slo in the pipeline, so no multipart uploads.\n"
          "allow_multipart_uploads = false\n\n"
          "[filter:tempauth]\nuse = egg:swift#tempauth\n"
          "user_test_tester = testing .admin\n\n"
          "[filter:cache]\nuse = egg:swift#memcache\n"
          "memcache_servers = 127.0.0.1:",
          listeners_[kMemcache].port, "\n\n");
      for (const char* filter :
           {"catch_errors", "gatekeeper", "healthcheck", "proxy-logging",
            "listing_formats", "copy", "dlo", "versioned_writes"}) {
        absl::StrAppend(&conf, "[filter:", filter, "]\nuse = egg:swift#",
                        absl::StrReplaceAll(filter, {{"-", "_"}}), "\n\n");
      }
    } else {
      absl::StrAppend(
          &conf, "[pipeline:main]\npipeline = healthcheck ", server.name,
          "\n\n[app:", server.name, "]\nuse = egg:swift#", kind,
          "\n\n[filter:healthcheck]\nuse = egg:swift#healthcheck\n");
    }
    const absl::Status status =
        WriteTextFile(etc / absl::StrCat(server.name, ".conf"), conf);
    if (!status.ok()) return status;
  }
  const std::string swift_conf = absl::StrCat(
      "[swift-hash]\nswift_hash_path_suffix = transeg-test\n"
      "swift_hash_path_prefix = transeg-test\n\n"
      "[storage-policy:0]\nname = Policy-0\ndefault = yes\n\n"
      "[swift-constraints]\nmax_file_size = ",
      kMaxObjectBytes, "\n");
  absl::Status status = WriteTextFile(etc / "swift.conf", swift_conf);
  if (status.ok())
    status = WriteTextFile(etc / "launch_swift.py", kLaunchScript);
  return status;
}

absl::StatusOr<std::unique_ptr<SwiftServer>> SwiftServer::Start(
    const std::filesystem::path& dir) {
  const std::string missing = MissingPrerequisite();
  if (!missing.empty()) return absl::FailedPreconditionError(missing);
  absl::Status status;
  for (int attempt = 0; attempt < kStartAttempts; ++attempt) {
    absl::StatusOr<std::vector<int>> ports = PickFreePorts(kNumPorts);
    if (!ports.ok()) return ports.status();
    std::unique_ptr<SwiftServer> server(new SwiftServer(dir, *ports));
    // A failed attempt's logs, rings and configuration go: new ports.
    std::error_code ec;
    std::filesystem::remove_all(dir / "log", ec);
    std::filesystem::remove_all(dir / "etc", ec);
    status = server->WriteFiles();
    if (!status.ok()) return status;
    status = server->StartProcesses();
    if (status.ok()) return server;
    if (!server->LogsMention("Could not bind") &&
        !server->LogsMention("Address already in use")) {
      break;
    }
  }
  return status;
}

absl::Status SwiftServer::StartProcesses() {
  for (Process& process : processes_) {
    absl::StatusOr<pid_t> pid = Spawn(
        process.argv, dir_ / "log" / absl::StrCat(process.name, ".log"), dir_);
    if (!pid.ok()) {
      Kill();
      return pid.status();
    }
    process.pid = *pid;
  }
  return WaitUntilServing();
}

absl::Status SwiftServer::WaitUntilServing() {
  const auto deadline = steady_clock::now() + kStartTimeout;
  std::vector<bool> serving(listeners_.size(), false);
  while (true) {
    for (Process& process : processes_) {
      bool ended = false;
      const std::string how = Reap(process.pid, WNOHANG, &ended);
      if (ended) {
        process.pid = -1;
        Kill();
        return absl::UnavailableError(
            absl::StrCat("Swift test server: ", process.name, " ended (", how,
                         ") while starting\n", LogTails()));
      }
    }
    bool all = true;
    for (size_t i = 0; i < listeners_.size(); ++i) {
      if (!serving[i])
        serving[i] = Answers(listeners_[i].port, listeners_[i].http);
      all = all && serving[i];
    }
    if (all) return absl::OkStatus();
    if (steady_clock::now() > deadline) {
      std::vector<std::string> silent;
      for (size_t i = 0; i < listeners_.size(); ++i) {
        if (!serving[i]) silent.push_back(listeners_[i].name);
      }
      Kill();
      return absl::UnavailableError(absl::StrCat(
          "Swift test server: no answer from ", absl::StrJoin(silent, ", "),
          " within ", kStartTimeout.count(), " s\n", LogTails()));
    }
    std::this_thread::sleep_for(kPollInterval);
  }
}

void SwiftServer::WaitUntilRefused() const {
  // Swift's servers end on their launcher's death (PR_SET_PDEATHSIG), a
  // moment after it: wait for their ports to close, so that "stopped"
  // means that no request can be served any more.
  const auto deadline = steady_clock::now() + kStopTimeout;
  for (const Listener& listener : listeners_) {
    while (Answers(listener.port, /*http=*/false) &&
           steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
}

void SwiftServer::Stop() {
  for (const Process& process : processes_) {
    if (process.pid > 0) ::kill(-process.pid, SIGTERM);
  }
  const auto deadline = steady_clock::now() + kStopTimeout;
  for (Process& process : processes_) {
    while (process.pid > 0) {
      bool ended = false;
      Reap(process.pid, WNOHANG, &ended);
      if (ended) {
        process.pid = -1;
      } else if (steady_clock::now() > deadline) {
        ::kill(-process.pid, SIGKILL);
        Reap(process.pid, 0, &ended);
        process.pid = -1;
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
  }
  WaitUntilRefused();
}

void SwiftServer::Kill() {
  bool killed = false;
  for (const Process& process : processes_) {
    if (process.pid > 0) {
      ::kill(-process.pid, SIGKILL);
      killed = true;
    }
  }
  for (Process& process : processes_) {
    if (process.pid <= 0) continue;
    bool ended = false;
    Reap(process.pid, 0, &ended);
    process.pid = -1;
  }
  if (killed) WaitUntilRefused();
}

absl::Status SwiftServer::Restart() {
  Stop();
  return StartProcesses();
}

bool SwiftServer::LogsMention(const std::string& text) const {
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator(dir_ / "log", ec)) {
    std::ifstream in(entry.path(), std::ios::binary);
    std::stringstream log;
    log << in.rdbuf();
    if (log.str().find(text) != std::string::npos) return true;
  }
  return false;
}

std::string SwiftServer::LogTails(int lines) const {
  std::vector<std::filesystem::path> logs;
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator(dir_ / "log", ec)) {
    logs.push_back(entry.path());
  }
  std::sort(logs.begin(), logs.end());
  std::string tails;
  for (const std::filesystem::path& log : logs) {
    absl::StrAppend(&tails, "--- ", log.string(), " (last ", lines,
                    " lines):\n", Tail(log, lines));
  }
  return tails;
}

namespace {

size_t AppendTo(char* data, size_t size, size_t count, void* out) {
  static_cast<std::string*>(out)->append(data, size * count);
  return size * count;
}

}  // namespace

SwiftServer::Answer SwiftServer::SignedRequest(const std::string& method,
                                               const std::string& url,
                                               const std::string& body) {
  curl_global_init(CURL_GLOBAL_DEFAULT);
  CURL* curl = curl_easy_init();
  curl_slist* headers = curl_slist_append(
      nullptr, absl::StrCat("x-amz-content-sha256: ", Sha256Hex(body)).c_str());
  headers =
      curl_slist_append(headers, "Content-Type: application/octet-stream");
  Answer answer;
  curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
  curl_easy_setopt(
      curl, CURLOPT_AWS_SIGV4,
      absl::StrCat("aws:amz:", SwiftServer::kRegion, ":s3").c_str());
  curl_easy_setopt(curl, CURLOPT_USERNAME, SwiftServer::kAccessKeyId);
  curl_easy_setopt(curl, CURLOPT_PASSWORD, SwiftServer::kSecretAccessKey);
  curl_easy_setopt(curl, CURLOPT_HTTPHEADER, headers);
  curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, &AppendTo);
  curl_easy_setopt(curl, CURLOPT_WRITEDATA, &answer.body);
  if (method == "PUT") {
    curl_easy_setopt(curl, CURLOPT_CUSTOMREQUEST, "PUT");
    curl_easy_setopt(curl, CURLOPT_POSTFIELDS, body.c_str());
    curl_easy_setopt(curl, CURLOPT_POSTFIELDSIZE_LARGE,
                     static_cast<curl_off_t>(body.size()));
  }
  if (curl_easy_perform(curl) == CURLE_OK) {
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &answer.status);
  }
  curl_slist_free_all(headers);
  curl_easy_cleanup(curl);
  return answer;
}

}  // namespace transeg::testing
