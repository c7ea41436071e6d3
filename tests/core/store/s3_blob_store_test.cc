// S3BlobStore against a real OpenStack Swift (s3api), started by the tests
// (tests/testing/swift_server.h). Skipped, naming the package, where Swift
// is not installed.
#include "core/store/s3_blob_store.h"

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/swift_server.h"

namespace transeg::store {
namespace {

using ::transeg::testing::SwiftServer;

std::string RandomBytes(size_t size, uint32_t seed) {
  std::mt19937 random(seed);
  std::string bytes(size, '\0');
  for (char& c : bytes) c = static_cast<char>(random() & 0xff);
  return bytes;
}

// A port nothing listens on (bound, then released).
int ClosedPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address));
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
  ::close(fd);
  return ntohs(address.sin_port);
}

S3Options SwiftOptions(const std::string& endpoint, const std::string& bucket,
                       const std::string& key_prefix = "") {
  S3Options options;
  options.endpoint = endpoint;
  options.bucket = bucket;
  options.region = SwiftServer::kRegion;
  options.access_key_id = SwiftServer::kAccessKeyId;
  options.secret_access_key = SwiftServer::kSecretAccessKey;
  options.key_prefix = key_prefix;
  options.timeout_ms = 10000;
  return options;
}

size_t Count(const std::string& text, const std::string& needle) {
  size_t count = 0;
  for (size_t at = text.find(needle); at != std::string::npos;
       at = text.find(needle, at + 1)) {
    ++count;
  }
  return count;
}

TEST(S3BlobStoreOptionsTest, RejectsMalformedOptionsWithoutQuotingThem) {
  const S3Options good = SwiftOptions("http://127.0.0.1:1", "frames");
  struct {
    const char* what;
    S3Options options;
  } cases[] = {
      {"scheme", good}, {"userinfo", good}, {"path", good},    {"bucket", good},
      {"secret", good}, {"prefix", good},   {"timeout", good},
  };
  cases[0].options.endpoint = "ftp://127.0.0.1";
  cases[1].options.endpoint = "http://AKIDEXAMPLE:hunter2-secret@127.0.0.1";
  cases[2].options.endpoint = "http://127.0.0.1:8080/s3";
  cases[3].options.bucket = "Frames_Bucket";
  cases[4].options.secret_access_key = "";
  cases[5].options.key_prefix = "blobs dir/";
  cases[6].options.timeout_ms = 0;
  for (const auto& c : cases) {
    absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
        S3BlobStore::Open(c.options);
    EXPECT_EQ(store.status().code(), absl::StatusCode::kInvalidArgument)
        << c.what << ": " << store.status();
    EXPECT_FALSE(absl::StrContains(store.status().message(), "hunter2"))
        << store.status();
  }
}

TEST(S3BlobStoreOptionsTest, UnreachableEndpointIsUnavailableNamingIt) {
  const std::string endpoint = absl::StrCat("http://127.0.0.1:", ClosedPort());
  absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
      S3BlobStore::Open(SwiftOptions(endpoint, "frames"));
  EXPECT_EQ(store.status().code(), absl::StatusCode::kUnavailable)
      << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), endpoint))
      << store.status();
  EXPECT_FALSE(absl::StrContains(store.status().message(),
                                 SwiftServer::kSecretAccessKey))
      << store.status();
}

// One Swift for the whole suite (start-up costs seconds); each test uses
// its own bucket.
class S3BlobStoreTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!SwiftServer::MissingPrerequisite().empty()) return;
    dir_ = new testing::ScopedTempDir;
    absl::StatusOr<std::unique_ptr<SwiftServer>> swift =
        SwiftServer::Start(dir_->path());
    if (swift.ok()) {
      swift_ = swift->release();
    } else {
      start_error_ = swift.status().ToString();
    }
  }
  static void TearDownTestSuite() {
    delete swift_;
    swift_ = nullptr;
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    TRANSEG_REQUIRE_SWIFT();
    ASSERT_NE(swift_, nullptr) << start_error_;
  }

  // Creates `bucket` and opens a store on it.
  std::unique_ptr<S3BlobStore> OpenBucket(const std::string& bucket,
                                          const std::string& key_prefix = "") {
    const S3Options options =
        SwiftOptions(swift_->endpoint(), bucket, key_prefix);
    const absl::Status created = S3BlobStore::CreateBucket(options);
    EXPECT_TRUE(created.ok()) << created << "\n" << swift_->LogTails();
    absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
        S3BlobStore::Open(options);
    EXPECT_TRUE(store.ok()) << store.status() << "\n" << swift_->LogTails();
    return store.ok() ? std::move(*store) : nullptr;
  }

  static inline testing::ScopedTempDir* dir_ = nullptr;
  static inline SwiftServer* swift_ = nullptr;
  static inline std::string start_error_;
};

TEST_F(S3BlobStoreTest, RoundTripsUnderThePrefix) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("round-trip", "blobs/");
  ASSERT_NE(store, nullptr);
  // A few hundred KB (a frame), and 2 MiB: over 1 MiB curl sends the body
  // only after the server's "100 Continue".
  for (const size_t size : {size_t{300} << 10, size_t{2} << 20}) {
    SCOPED_TRACE(size);
    const std::string bytes = RandomBytes(size, 1);
    absl::StatusOr<std::string> digest = store->Put(bytes);
    ASSERT_TRUE(digest.ok()) << digest.status();
    EXPECT_EQ(*digest, Sha256Hex(bytes));
    absl::StatusOr<std::string> read = store->Get(*digest);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_TRUE(*read == bytes);
    // The object is <bucket>/<key_prefix><digest>, path-style.
    const SwiftServer::Answer raw = SwiftServer::SignedRequest(
        "GET", absl::StrCat(swift_->endpoint(), "/round-trip/blobs/", *digest));
    EXPECT_EQ(raw.status, 200);
    EXPECT_TRUE(raw.body == bytes);
  }
}

TEST_F(S3BlobStoreTest, SameBytesTwiceIsOneObjectWithOneDigest) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("same-twice");
  ASSERT_NE(store, nullptr);
  const std::string bytes = RandomBytes(10 * 1024, 2);
  absl::StatusOr<std::string> first = store->Put(bytes);
  absl::StatusOr<std::string> second = store->Put(bytes);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(*first, *second);
  const SwiftServer::Answer listing = SwiftServer::SignedRequest(
      "GET", absl::StrCat(swift_->endpoint(), "/same-twice"));
  EXPECT_EQ(listing.status, 200);
  EXPECT_EQ(Count(listing.body, "<Key>"), 1u) << listing.body;
}

TEST_F(S3BlobStoreTest, MissingDigestIsNotFound) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("missing");
  ASSERT_NE(store, nullptr);
  const std::string digest = Sha256Hex("never stored");
  absl::StatusOr<std::string> read = store->Get(digest);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kNotFound) << read.status();
  EXPECT_TRUE(absl::StrContains(read.status().message(), digest));
}

TEST_F(S3BlobStoreTest, MalformedDigestIsInvalidArgument) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("malformed");
  ASSERT_NE(store, nullptr);
  const std::string upper = absl::AsciiStrToUpper(Sha256Hex("x"));
  for (const std::string& digest :
       {std::string("../../etc/passwd"), std::string("abc"), upper,
        Sha256Hex("x").substr(1)}) {
    EXPECT_EQ(store->Get(digest).status().code(),
              absl::StatusCode::kInvalidArgument)
        << digest;
  }
}

TEST_F(S3BlobStoreTest, TamperedObjectIsDataLoss) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("tampered", "blobs/");
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::string> digest = store->Put(RandomBytes(4096, 3));
  ASSERT_TRUE(digest.ok()) << digest.status();
  const SwiftServer::Answer overwrite = SwiftServer::SignedRequest(
      "PUT", absl::StrCat(swift_->endpoint(), "/tampered/blobs/", *digest),
      "other bytes under the same name");
  ASSERT_EQ(overwrite.status, 200) << overwrite.body;
  absl::StatusOr<std::string> read = store->Get(*digest);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss) << read.status();
  EXPECT_TRUE(absl::StrContains(read.status().message(), *digest));
}

TEST_F(S3BlobStoreTest, WrongSecretIsPermissionDeniedWithoutTheSecret) {
  ASSERT_NE(OpenBucket("wrong-secret"), nullptr);
  S3Options options = SwiftOptions(swift_->endpoint(), "wrong-secret");
  options.secret_access_key = "not-the-secret-0xC0FFEE";
  options.session_token = "session-token-0xBADC0DE";
  absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
      S3BlobStore::Open(options);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kPermissionDenied)
      << store.status();
  const std::string message(store.status().message());
  EXPECT_TRUE(absl::StrContains(message, "SignatureDoesNotMatch")) << message;
  EXPECT_FALSE(absl::StrContains(message, "0xC0FFEE")) << message;
  EXPECT_FALSE(absl::StrContains(message, "0xBADC0DE")) << message;
  EXPECT_FALSE(absl::StrContains(message, SwiftServer::kAccessKeyId))
      << message;
}

TEST_F(S3BlobStoreTest, SessionTokenIsSentAndSigned) {
  ASSERT_NE(OpenBucket("with-token"), nullptr);
  S3Options options = SwiftOptions(swift_->endpoint(), "with-token");
  options.session_token = "session-token-0xBADC0DE";
  // tempauth ignores the token, but Swift checks the signature over it.
  absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
      S3BlobStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<std::string> digest = (*store)->Put("with a session token");
  ASSERT_TRUE(digest.ok()) << digest.status();
  EXPECT_FALSE(absl::StrContains((*store)->Location(), "0xBADC0DE"));
}

TEST_F(S3BlobStoreTest, AbsentBucketIsNotFoundOnOpen) {
  absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
      S3BlobStore::Open(SwiftOptions(swift_->endpoint(), "no-such-bucket"));
  EXPECT_EQ(store.status().code(), absl::StatusCode::kNotFound)
      << store.status();
  EXPECT_TRUE(absl::StrContains(store.status().message(), "no-such-bucket"))
      << store.status();
}

TEST_F(S3BlobStoreTest, CreateBucketTwiceIsOk) {
  const S3Options options = SwiftOptions(swift_->endpoint(), "created-twice");
  EXPECT_TRUE(S3BlobStore::CreateBucket(options).ok());
  const absl::Status again = S3BlobStore::CreateBucket(options);
  EXPECT_TRUE(again.ok()) << again;
}

TEST_F(S3BlobStoreTest, OversizedBlobIsResourceExhausted) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("oversized");
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::string> digest =
      store->Put(std::string(SwiftServer::kMaxObjectBytes + 1, 'x'));
  EXPECT_EQ(digest.status().code(), absl::StatusCode::kResourceExhausted)
      << digest.status();
  EXPECT_TRUE(absl::StrContains(digest.status().message(), "EntityTooLarge"))
      << digest.status();
}

TEST_F(S3BlobStoreTest, LocationNamesBucketAndEndpointOnly) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("location", "blobs/");
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->Location(),
            absl::StrCat("s3://location/blobs/ at ", swift_->endpoint()));
}

TEST_F(S3BlobStoreTest, ConcurrentPutsFromEightThreads) {
  std::unique_ptr<S3BlobStore> store = OpenBucket("concurrent");
  ASSERT_NE(store, nullptr);
  constexpr int kThreads = 8;
  constexpr int kBlobsPerThread = 4;
  const std::string shared = RandomBytes(20 * 1024, 99);
  std::vector<std::vector<absl::StatusOr<std::string>>> digests(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kBlobsPerThread; ++i) {
        digests[t].push_back(
            store->Put(RandomBytes(50 * 1024, 1000 + t * 10 + i)));
      }
      digests[t].push_back(store->Put(shared));  // the same bytes from all
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (int t = 0; t < kThreads; ++t) {
    for (int i = 0; i < kBlobsPerThread; ++i) {
      ASSERT_TRUE(digests[t][i].ok()) << digests[t][i].status();
      absl::StatusOr<std::string> read = store->Get(*digests[t][i]);
      ASSERT_TRUE(read.ok()) << read.status();
      EXPECT_TRUE(*read == RandomBytes(50 * 1024, 1000 + t * 10 + i));
    }
    ASSERT_TRUE(digests[t][kBlobsPerThread].ok())
        << digests[t][kBlobsPerThread].status();
    EXPECT_EQ(*digests[t][kBlobsPerThread], Sha256Hex(shared));
  }
}

// A Swift of its own: stopping and killing it must not disturb the suite's.
TEST(S3BlobStoreOutageTest, DownServerIsUnavailableThenRecovers) {
  TRANSEG_REQUIRE_SWIFT();
  testing::ScopedTempDir dir;
  absl::StatusOr<std::unique_ptr<SwiftServer>> swift =
      SwiftServer::Start(dir.path());
  ASSERT_TRUE(swift.ok()) << swift.status();
  const std::string endpoint = (*swift)->endpoint();
  const S3Options options = SwiftOptions(endpoint, "outage");
  ASSERT_TRUE(S3BlobStore::CreateBucket(options).ok());
  absl::StatusOr<std::unique_ptr<S3BlobStore>> store =
      S3BlobStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<std::string> before = (*store)->Put("stored before");
  ASSERT_TRUE(before.ok()) << before.status();

  // Stopped (SIGTERM), then killed (SIGKILL): the store keeps its pooled
  // connections across both and must notice they are dead.
  for (const bool kill : {false, true}) {
    SCOPED_TRACE(kill ? "killed" : "stopped");
    if (kill) {
      (*swift)->Kill();
    } else {
      (*swift)->Stop();
    }
    absl::StatusOr<std::string> put = (*store)->Put("stored while down");
    EXPECT_EQ(put.status().code(), absl::StatusCode::kUnavailable)
        << put.status();
    EXPECT_TRUE(absl::StrContains(put.status().message(), endpoint))
        << put.status();
    absl::StatusOr<std::string> get = (*store)->Get(*before);
    EXPECT_EQ(get.status().code(), absl::StatusCode::kUnavailable)
        << get.status();
    EXPECT_EQ(S3BlobStore::Open(options).status().code(),
              absl::StatusCode::kUnavailable);

    const absl::Status restarted = (*swift)->Restart();
    ASSERT_TRUE(restarted.ok()) << restarted;
    absl::StatusOr<std::string> read = (*store)->Get(*before);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_EQ(*read, "stored before");
    absl::StatusOr<std::string> put_again =
        (*store)->Put(absl::StrCat("stored after ", kill));
    EXPECT_TRUE(put_again.ok()) << put_again.status();
  }
}

}  // namespace
}  // namespace transeg::store
