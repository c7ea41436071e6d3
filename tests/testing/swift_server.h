// File: tests/testing/swift_server.h
//
// A real S3-compatible object store for tests: OpenStack Swift from Debian 12
// (python3-swift), all in one, under a test's temporary directory: Swift's
// account, container and object servers (one device, one replica) and its
// proxy with the s3api and tempauth middleware, each a process of its own
// on a free loopback port, plus memcached (tempauth's token cache). Nothing
// is mocked: requests are signed, checked and written to disk (fsync) as in
// production.
//
// Example:
//   TRANSEG_REQUIRE_SWIFT();
//   testing::ScopedTempDir dir;
//   auto swift = testing::SwiftServer::Start(dir.path());
//   ASSERT_TRUE(swift.ok()) << swift.status();
//   options.endpoint = (*swift)->endpoint();
//   options.access_key_id = testing::SwiftServer::kAccessKeyId;
//   ...
//   (*swift)->Stop();     // "object store down"
//   (*swift)->Restart();  // back, same endpoint and data
//
// The servers die with the test: the destructor kills them, and every one
// is started with PR_SET_PDEATHSIG, so even a test binary that is killed (a
// ctest timeout) leaves no server behind. REQUIRES: Start and Restart are
// called from a thread that outlives the server (the test's main thread),
// since the kernel ties PR_SET_PDEATHSIG to the thread that forked.
#ifndef TRANSEG_TESTS_TESTING_SWIFT_SERVER_H_
#define TRANSEG_TESTS_TESTING_SWIFT_SERVER_H_

#include <sys/types.h>

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gtest/gtest.h"

namespace transeg::testing {

class SwiftServer {
 public:
  // The one tempauth user (account "test", user "tester", an admin of its
  // account), as an S3 access key and secret.
  static constexpr char kAccessKeyId[] = "test:tester";
  static constexpr char kSecretAccessKey[] = "testing";
  // s3api's location, the region requests must be signed for.
  static constexpr char kRegion[] = "us-east-1";
  // Objects larger than this are refused with EntityTooLarge (swift.conf's
  // max_file_size): "no room" without filling a disk.
  static constexpr size_t kMaxObjectBytes = size_t{4} << 20;

  // Empty when Start can run on this machine; otherwise why not, naming the
  // Debian package to install (deploy/install-deps.sh installs them).
  static std::string MissingPrerequisite();

  // Writes the configuration, rings and an empty device under `dir` (which
  // must exist and outlive the server; logs go to <dir>/log), starts the
  // servers and waits until each answers (/healthcheck), at most 30 s
  // (about 3 s on a 2-core machine busy with a parallel build). A port
  // taken by someone else between choosing and binding it is retried with
  // new ports.
  // Errors: FAILED_PRECONDITION when MissingPrerequisite() is not empty;
  // UNAVAILABLE when a server exits or does not answer in time, with the
  // tail of every log; INTERNAL when a file or process cannot be made.
  static absl::StatusOr<std::unique_ptr<SwiftServer>> Start(
      const std::filesystem::path& dir);

  // Kills the processes (Kill()).
  ~SwiftServer();
  SwiftServer(const SwiftServer&) = delete;
  SwiftServer& operator=(const SwiftServer&) = delete;

  // "http://127.0.0.1:<proxy port>", the same across Restart().
  const std::string& endpoint() const { return endpoint_; }

  // Stops every process (SIGTERM, SIGKILL after 5 s) and reaps it: the
  // endpoint then refuses connections. The stored objects stay on disk.
  void Stop();

  // Kills every process at once (SIGKILL), as a crash or power cut would.
  void Kill();

  // Starts the processes again on the same ports and data (stopping them
  // first if they run) and waits as Start does. Errors: as Start's.
  absl::Status Restart();

  // The last `lines` lines of each process's log, for failure messages.
  std::string LogTails(int lines = 15) const;

  // The answer to a SignedRequest: HTTP status (0 when no answer came) and
  // body.
  struct Answer {
    long status = 0;  // NOLINT(runtime/int): curl's type
    std::string body;
  };
  // One request signed with this server's key (SigV4, as S3BlobStore signs
  // its own), for what the store under test would never send: overwriting
  // an object with other bytes (a corrupt blob), listing a bucket. `url` is
  // absolute; `method` is "GET" or "PUT" (with `body`).
  static Answer SignedRequest(const std::string& method, const std::string& url,
                              const std::string& body = "");

 private:
  // A process the fixture starts and reaps.
  struct Process {
    std::string name;               // "swift", "memcached"
    std::vector<std::string> argv;  // argv[0] is an absolute path
    pid_t pid = -1;                 // -1 when not running
  };
  // A server that must answer before Start returns.
  struct Listener {
    std::string name;   // "proxy-server", ..., "memcached"
    int port = 0;       // on 127.0.0.1
    bool http = false;  // answers GET /healthcheck (else: accepts)
  };

  SwiftServer(std::filesystem::path dir, const std::vector<int>& ports);

  absl::Status WriteFiles() const;
  absl::Status StartProcesses();
  absl::Status WaitUntilServing();
  void WaitUntilRefused() const;
  bool LogsMention(const std::string& text) const;

  const std::filesystem::path dir_;
  std::string endpoint_;
  std::vector<Process> processes_;
  std::vector<Listener> listeners_;
};

}  // namespace transeg::testing

// Skips the current test, with the reason, when Swift cannot run here.
#define TRANSEG_REQUIRE_SWIFT()                                 \
  do {                                                          \
    const std::string transeg_swift_missing_ =                  \
        ::transeg::testing::SwiftServer::MissingPrerequisite(); \
    if (!transeg_swift_missing_.empty()) {                      \
      GTEST_SKIP() << transeg_swift_missing_;                   \
    }                                                           \
  } while (false)

#endif  // TRANSEG_TESTS_TESTING_SWIFT_SERVER_H_
