#include "core/store/s3_blob_store.h"

#include <curl/curl.h>

#include <utility>
#include <vector>

#include "absl/base/call_once.h"
#include "absl/base/thread_annotations.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "core/util/sha256.h"
#include "core/util/status_macros.h"

namespace transeg::store {
namespace {

// SHA-256 of the empty payload, the x-amz-content-sha256 of HEAD and GET.
constexpr char kEmptyPayloadSha256[] =
    "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";

// Idle easy handles kept for reuse. Each keeps its connection open, so a
// steady stream of Puts does not pay a TCP (and TLS) handshake per call;
// beyond this many concurrent calls the extra handles are closed after use.
constexpr size_t kMaxIdleHandles = 8;

// The service's error text is quoted up to this length.
constexpr size_t kMaxQuotedChars = 300;

enum class Method { kHead, kGet, kPut };

const char* MethodName(Method method) {
  switch (method) {
    case Method::kHead:
      return "HEAD";
    case Method::kGet:
      return "GET";
    case Method::kPut:
      return "PUT";
  }
  return "?";
}

struct HttpResponse {
  long status = 0;  // NOLINT(runtime/int): curl's type
  std::string body;
};

// libcurl requires one curl_global_init before any other call, and it is
// not safe to race with other curl calls.
absl::Status InitCurlOnce() {
  static absl::once_flag once;
  static CURLcode result = CURLE_OK;
  absl::call_once(once, [] { result = curl_global_init(CURL_GLOBAL_DEFAULT); });
  if (result != CURLE_OK) {
    return absl::InternalError(
        absl::StrCat("curl_global_init failed: ", curl_easy_strerror(result)));
  }
  return absl::OkStatus();
}

bool IsLowerAlnum(char c) {
  return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9');
}

bool IsBucketName(absl::string_view name) {
  if (name.size() < 3 || name.size() > 63) return false;
  if (!IsLowerAlnum(name.front()) || !IsLowerAlnum(name.back())) return false;
  for (char c : name) {
    if (!IsLowerAlnum(c) && c != '.' && c != '-') return false;
  }
  return true;
}

bool IsKeyPrefix(absl::string_view prefix) {
  if (prefix.size() > 256) return false;
  for (char c : prefix) {
    const bool ok = IsLowerAlnum(c) || (c >= 'A' && c <= 'Z') || c == '.' ||
                    c == '_' || c == '/' || c == '-';
    if (!ok) return false;
  }
  return true;
}

// Credentials and the region go into request headers: printable ASCII
// without spaces, so that none can smuggle a header line.
bool IsHeaderToken(absl::string_view value) {
  for (char c : value) {
    if (c <= ' ' || c > '~') return false;
  }
  return true;
}

// Checks `options` and returns them with the endpoint's trailing '/'
// dropped. No message quotes the endpoint or a credential: a malformed
// endpoint may hold a password ("https://key:secret@host").
absl::StatusOr<S3Options> ValidatedOptions(S3Options options) {
  std::string& endpoint = options.endpoint;
  while (absl::EndsWith(endpoint, "/")) endpoint.pop_back();
  absl::string_view authority = endpoint;
  if (!absl::ConsumePrefix(&authority, "http://") &&
      !absl::ConsumePrefix(&authority, "https://")) {
    return absl::InvalidArgumentError(
        "S3 endpoint must start with http:// or https://");
  }
  if (absl::StrContains(authority, '@')) {
    return absl::InvalidArgumentError(
        "S3 endpoint must not hold credentials (user:password@); set "
        "access_key_id and secret_access_key instead");
  }
  if (authority.empty() || !IsHeaderToken(authority) ||
      authority.find_first_of("/?#") != absl::string_view::npos) {
    return absl::InvalidArgumentError(
        "S3 endpoint must be scheme://host[:port], without a path");
  }
  if (!IsBucketName(options.bucket)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "S3 bucket '", options.bucket,
        "' is not a bucket name (3-63 of [a-z0-9.-], starting and ending "
        "with a letter or digit)"));
  }
  if (options.region.empty() || !IsHeaderToken(options.region) ||
      absl::StrContains(options.region, ':')) {
    return absl::InvalidArgumentError(
        absl::StrCat("S3 region '", options.region, "' is malformed"));
  }
  if (options.access_key_id.empty() || options.secret_access_key.empty()) {
    return absl::InvalidArgumentError(
        "S3 access_key_id and secret_access_key are both required");
  }
  if (!IsHeaderToken(options.access_key_id) ||
      !IsHeaderToken(options.session_token)) {
    return absl::InvalidArgumentError(
        "S3 access_key_id or session_token holds spaces or control "
        "characters");
  }
  if (!IsKeyPrefix(options.key_prefix)) {
    return absl::InvalidArgumentError(
        absl::StrCat("S3 key_prefix '", options.key_prefix,
                     "' must be at most 256 characters of [A-Za-z0-9._/-]"));
  }
  if (options.timeout_ms <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "S3 timeout_ms must be positive, not ", options.timeout_ms));
  }
  return options;
}

// The text of the first <name>...</name> of an S3 error document, or "".
// S3 errors are flat (<Error><Code>..</Code><Message>..</Message>..), so
// a search is enough; the five XML entities are decoded.
std::string XmlElement(absl::string_view xml, absl::string_view name) {
  const std::string open = absl::StrCat("<", name, ">");
  const size_t begin = xml.find(open);
  if (begin == absl::string_view::npos) return "";
  const size_t text = begin + open.size();
  const size_t end = xml.find(absl::StrCat("</", name, ">"), text);
  if (end == absl::string_view::npos) return "";
  return absl::StrReplaceAll(xml.substr(text, end - text), {{"&lt;", "<"},
                                                            {"&gt;", ">"},
                                                            {"&quot;", "\""},
                                                            {"&apos;", "'"},
                                                            {"&amp;", "&"}});
}

// Transport failures that retrying later can cure: the service is down,
// overloaded, unreachable or slow.
bool IsTransientCurlError(CURLcode code) {
  switch (code) {
    case CURLE_COULDNT_RESOLVE_PROXY:
    case CURLE_COULDNT_RESOLVE_HOST:
    case CURLE_COULDNT_CONNECT:
    case CURLE_OPERATION_TIMEDOUT:
    case CURLE_SEND_ERROR:
    case CURLE_RECV_ERROR:
    case CURLE_GOT_NOTHING:
    case CURLE_PARTIAL_FILE:
    case CURLE_SSL_CONNECT_ERROR:
    case CURLE_HTTP2:
    case CURLE_HTTP2_STREAM:
      return true;
    default:
      return false;
  }
}

// An answer meaning "no room": the service's disks (507, MinIO's
// XMinioStorageFull), the object size limit (413, EntityTooLarge) or a
// quota (Ceph answers QuotaExceeded with a 403, so this is checked first).
bool IsNoRoom(long status, const std::string& code) {  // NOLINT(runtime/int)
  return status == 507 || status == 413 || code == "EntityTooLarge" ||
         code == "XMinioStorageFull" ||
         absl::StrContains(absl::AsciiStrToLower(code), "quota");
}

// An answer that S3 documents as "retry later".
bool IsTransientAnswer(long status,  // NOLINT(runtime/int)
                       const std::string& code) {
  return status == 500 || status == 502 || status == 503 || status == 504 ||
         code == "SlowDown" || code == "ServiceUnavailable" ||
         code == "InternalError" || code == "RequestTimeout";
}

size_t AppendToString(char* data, size_t size, size_t count, void* out) {
  static_cast<std::string*>(out)->append(data, size * count);
  return size * count;
}

// curl_slist_append that keeps the list when it fails (it returns null
// then, and the old list would leak).
bool AppendHeader(curl_slist** list, const std::string& header) {
  curl_slist* appended = curl_slist_append(*list, header.c_str());
  if (appended == nullptr) return false;
  *list = appended;
  return true;
}

}  // namespace

// One S3 endpoint and bucket with its credentials: signs and sends
// requests, and turns answers into Status. Thread-safe.
class S3BlobStore::Client {
 public:
  explicit Client(S3Options options)
      : options_(std::move(options)),
        sigv4_(absl::StrCat("aws:amz:", options_.region, ":s3")) {}

  ~Client() {
    for (CURL* handle : idle_) curl_easy_cleanup(handle);
  }

  std::string BucketPath() const { return absl::StrCat("/", options_.bucket); }
  std::string ObjectPath(const std::string& digest) const {
    return absl::StrCat("/", options_.bucket, "/", options_.key_prefix, digest);
  }
  const S3Options& options() const { return options_; }

  std::string Location() const {
    return absl::StrCat("s3://", options_.bucket,
                        options_.key_prefix.empty() ? "" : "/",
                        options_.key_prefix, " at ", options_.endpoint);
  }

  // Sends one signed request for `path` ("/<bucket>[/<key>]") with `query`
  // ("" or "name=value") and, for PUT, `body`, whose SHA-256 hex is
  // `body_sha256`. Any HTTP answer is returned as is. Errors are the
  // transport's, described as `what` failing: UNAVAILABLE when the endpoint
  // cannot be reached (names it), INTERNAL otherwise.
  absl::StatusOr<HttpResponse> Send(Method method, const std::string& path,
                                    absl::string_view query,
                                    std::string_view body,
                                    absl::string_view body_sha256,
                                    absl::string_view what) const;

  // The Status for an unexpected answer to `what`, by HTTP status and S3
  // error code (see s3_blob_store.h for the mapping).
  absl::Status AnswerError(absl::string_view what,
                           const HttpResponse& response) const;

 private:
  // Removes every credential from `message` (defence in depth: no message
  // is built from one, but the service's text and curl's are quoted).
  std::string Scrubbed(std::string message) const {
    for (const std::string* credential :
         {&options_.secret_access_key, &options_.session_token,
          &options_.access_key_id}) {
      if (!credential->empty()) {
        absl::StrReplaceAll({{*credential, "<credential>"}}, &message);
      }
    }
    return message;
  }

  CURL* Acquire() const;
  void Release(CURL* handle) const;

  const S3Options options_;
  const std::string sigv4_;  // CURLOPT_AWS_SIGV4: provider, region, service
  mutable absl::Mutex mutex_;
  mutable std::vector<CURL*> idle_ ABSL_GUARDED_BY(mutex_);
};

CURL* S3BlobStore::Client::Acquire() const {
  {
    absl::MutexLock lock(&mutex_);
    if (!idle_.empty()) {
      CURL* handle = idle_.back();
      idle_.pop_back();
      return handle;
    }
  }
  return curl_easy_init();
}

void S3BlobStore::Client::Release(CURL* handle) const {
  // Reset drops the options pointing into the finished call's frame (error
  // buffer, headers, body) but keeps the handle's open connection.
  curl_easy_reset(handle);
  {
    absl::MutexLock lock(&mutex_);
    if (idle_.size() < kMaxIdleHandles) {
      idle_.push_back(handle);
      return;
    }
  }
  curl_easy_cleanup(handle);
}

absl::StatusOr<HttpResponse> S3BlobStore::Client::Send(
    Method method, const std::string& path, absl::string_view query,
    std::string_view body, absl::string_view body_sha256,
    absl::string_view what) const {
  CURL* handle = Acquire();
  if (handle == nullptr) return absl::InternalError("curl_easy_init failed");

  // Signing with curl 7.88's CURLOPT_AWS_SIGV4 (what it does and does not):
  //  - it signs Host, X-Amz-Date and every header set here, lowercased; it
  //    does not add x-amz-content-sha256, which S3 and Swift require, so it
  //    is set here (for a PUT: the blob's digest, which the service checks
  //    against the bytes it received);
  //  - it signs a removal header ("Expect:", "Content-Type:") that it then
  //    does not send, so the signature never matches: none is used, and a
  //    PUT names its Content-Type instead of removing curl's default;
  //  - CURLOPT_USERPWD splits "key:secret" at the first ':', and Swift's
  //    access keys are "account:user": the two parts are set separately.
  curl_slist* headers = nullptr;
  bool headers_ok = AppendHeader(
      &headers, absl::StrCat("x-amz-content-sha256: ", body_sha256));
  if (!options_.session_token.empty()) {
    headers_ok &= AppendHeader(&headers, absl::StrCat("x-amz-security-token: ",
                                                      options_.session_token));
  }
  if (method == Method::kPut) {
    headers_ok &=
        AppendHeader(&headers, "Content-Type: application/octet-stream");
  }
  if (!headers_ok) {
    curl_slist_free_all(headers);
    curl_easy_cleanup(handle);
    return absl::InternalError("out of memory building an S3 request");
  }

  const std::string url =
      absl::StrCat(options_.endpoint, path, query.empty() ? "" : "?", query);
  char curl_error[CURL_ERROR_SIZE] = {0};
  HttpResponse response;
  curl_easy_setopt(handle, CURLOPT_URL, url.c_str());
  CURLcode setup = curl_easy_setopt(handle, CURLOPT_AWS_SIGV4, sigv4_.c_str());
  if (setup == CURLE_OK) {
    setup = curl_easy_setopt(handle, CURLOPT_PROTOCOLS_STR, "http,https");
  }
  curl_easy_setopt(handle, CURLOPT_USERNAME, options_.access_key_id.c_str());
  curl_easy_setopt(handle, CURLOPT_PASSWORD,
                   options_.secret_access_key.c_str());
  curl_easy_setopt(handle, CURLOPT_HTTPHEADER, headers);
  // No signals: curl is used from many threads (curl's thread-safety rule).
  curl_easy_setopt(handle, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(handle, CURLOPT_TIMEOUT_MS,
                   static_cast<long>(options_.timeout_ms));  // NOLINT
  curl_easy_setopt(handle, CURLOPT_CONNECTTIMEOUT_MS,
                   static_cast<long>(options_.timeout_ms));  // NOLINT
  curl_easy_setopt(handle, CURLOPT_ERRORBUFFER, curl_error);
  curl_easy_setopt(handle, CURLOPT_WRITEFUNCTION, &AppendToString);
  curl_easy_setopt(handle, CURLOPT_WRITEDATA, &response.body);
  switch (method) {
    case Method::kHead:
      curl_easy_setopt(handle, CURLOPT_NOBODY, 1L);
      break;
    case Method::kGet:
      curl_easy_setopt(handle, CURLOPT_HTTPGET, 1L);
      break;
    case Method::kPut:
      // POSTFIELDS under a PUT sends the buffer with its Content-Length in
      // one go (CURLOPT_UPLOAD would need a read callback). A null pointer
      // would make curl read stdin, hence "" for an empty body.
      curl_easy_setopt(handle, CURLOPT_CUSTOMREQUEST, "PUT");
      curl_easy_setopt(handle, CURLOPT_POSTFIELDS,
                       body.empty() ? "" : body.data());
      curl_easy_setopt(handle, CURLOPT_POSTFIELDSIZE_LARGE,
                       static_cast<curl_off_t>(body.size()));
      break;
  }

  const CURLcode result = setup == CURLE_OK ? curl_easy_perform(handle) : setup;
  curl_slist_free_all(headers);
  if (result != CURLE_OK) {
    const std::string detail =
        curl_error[0] != '\0' ? curl_error : curl_easy_strerror(result);
    // A handle whose transfer failed is not reused: its connection is dead
    // or in an unknown state.
    curl_easy_cleanup(handle);
    if (setup != CURLE_OK) {
      return absl::InternalError(absl::StrCat(
          "libcurl lacks AWS SigV4 signing (7.85 or newer needed): ", detail));
    }
    const std::string message = Scrubbed(absl::StrCat(
        what, " in ", Location(), ": ", MethodName(method),
        " failed, S3 endpoint ", options_.endpoint, " unreachable: ", detail));
    if (IsTransientCurlError(result)) return absl::UnavailableError(message);
    return absl::InternalError(message);
  }
  curl_easy_getinfo(handle, CURLINFO_RESPONSE_CODE, &response.status);
  Release(handle);
  return response;
}

absl::Status S3BlobStore::Client::AnswerError(
    absl::string_view what, const HttpResponse& response) const {
  // A HEAD answer has no body, hence no error code: the status must do.
  const std::string code = XmlElement(response.body, "Code");
  std::string text = XmlElement(response.body, "Message");
  if (text.size() > kMaxQuotedChars) text.resize(kMaxQuotedChars);
  const std::string message = Scrubbed(absl::StrCat(
      what, " in ", Location(), ": HTTP ", response.status,
      code.empty() ? "" : " ", code, text.empty() ? "" : ": ", text));
  if (IsNoRoom(response.status, code)) {
    return absl::ResourceExhaustedError(message);
  }
  if (IsTransientAnswer(response.status, code)) {
    return absl::UnavailableError(message);
  }
  // Not UNAUTHENTICATED, even for a bad signature: the error travels to the
  // service's own callers, whose credentials are not the ones refused.
  if (response.status == 401 || response.status == 403) {
    return absl::PermissionDeniedError(message);
  }
  if (response.status == 404) return absl::NotFoundError(message);
  return absl::InternalError(message);
}

S3BlobStore::S3BlobStore(std::unique_ptr<Client> client)
    : client_(std::move(client)) {}

S3BlobStore::~S3BlobStore() = default;

namespace {

absl::StatusOr<S3Options> PreparedOptions(const S3Options& options) {
  TRANSEG_ASSIGN_OR_RETURN(S3Options validated, ValidatedOptions(options));
  TRANSEG_RETURN_IF_ERROR(InitCurlOnce());
  return validated;
}

}  // namespace

absl::StatusOr<std::unique_ptr<S3BlobStore>> S3BlobStore::Open(
    const S3Options& options) {
  TRANSEG_ASSIGN_OR_RETURN(S3Options validated, PreparedOptions(options));
  auto client = std::make_unique<Client>(std::move(validated));
  // A listing of zero keys rather than HEAD: same permission (ListBucket),
  // but a refusal comes with its S3 error code.
  constexpr absl::string_view kWhat = "checking the bucket";
  TRANSEG_ASSIGN_OR_RETURN(
      HttpResponse response,
      client->Send(Method::kGet, client->BucketPath(), "max-keys=0", {},
                   kEmptyPayloadSha256, kWhat));
  if (response.status == 404) {
    return absl::NotFoundError(absl::StrCat(
        "S3 bucket '", client->options().bucket, "' does not exist at ",
        client->options().endpoint, " (create it first, e.g. with ",
        "S3BlobStore::CreateBucket)"));
  }
  if (response.status != 200) return client->AnswerError(kWhat, response);
  return std::unique_ptr<S3BlobStore>(new S3BlobStore(std::move(client)));
}

absl::Status S3BlobStore::CreateBucket(const S3Options& options) {
  TRANSEG_ASSIGN_OR_RETURN(S3Options validated, PreparedOptions(options));
  const Client client(std::move(validated));
  // us-east-1 is the default location; any other must be named (AWS
  // refuses the request otherwise, Swift checks it against its own).
  std::string body;
  if (client.options().region != "us-east-1") {
    body = absl::StrCat(
        "<CreateBucketConfiguration "
        "xmlns=\"http://s3.amazonaws.com/doc/2006-03-01/"
        "\"><LocationConstraint>",
        client.options().region,
        "</LocationConstraint></CreateBucketConfiguration>");
  }
  constexpr absl::string_view kWhat = "creating the bucket";
  TRANSEG_ASSIGN_OR_RETURN(HttpResponse response,
                           client.Send(Method::kPut, client.BucketPath(), "",
                                       body, Sha256Hex(body), kWhat));
  if (response.status == 200) return absl::OkStatus();
  const std::string code = XmlElement(response.body, "Code");
  if (response.status == 409 && code == "BucketAlreadyOwnedByYou") {
    return absl::OkStatus();
  }
  if (response.status == 409 && code == "BucketAlreadyExists") {
    return absl::AlreadyExistsError(absl::StrCat(
        "S3 bucket '", client.options().bucket,
        "' belongs to another account at ", client.options().endpoint));
  }
  return client.AnswerError(kWhat, response);
}

absl::StatusOr<std::string> S3BlobStore::Put(std::string_view bytes) {
  const std::string digest = Sha256Hex(bytes);
  const std::string path = client_->ObjectPath(digest);
  // Content-addressed: an object under this name holds these bytes (or a
  // Get will report that it does not), so it is not sent again.
  const std::string what = absl::StrCat("storing blob ", digest);
  TRANSEG_ASSIGN_OR_RETURN(
      HttpResponse head,
      client_->Send(Method::kHead, path, "", {}, kEmptyPayloadSha256, what));
  if (head.status == 200) return digest;
  if (head.status != 404) return client_->AnswerError(what, head);
  // The payload hash is the digest itself: the service refuses the PUT
  // (BadDigest) unless the bytes it received hash to the blob's name.
  TRANSEG_ASSIGN_OR_RETURN(
      HttpResponse put,
      client_->Send(Method::kPut, path, "", bytes, digest, what));
  if (put.status != 200) return client_->AnswerError(what, put);
  return digest;
}

absl::StatusOr<std::string> S3BlobStore::Get(const std::string& digest) const {
  if (!IsSha256Hex(digest)) {
    return absl::InvalidArgumentError(
        absl::StrCat("'", digest, "' is not a sha256 digest"));
  }
  const std::string what = absl::StrCat("reading blob ", digest);
  TRANSEG_ASSIGN_OR_RETURN(
      HttpResponse response,
      client_->Send(Method::kGet, client_->ObjectPath(digest), "", {},
                    kEmptyPayloadSha256, what));
  if (response.status == 404) {
    return absl::NotFoundError(
        absl::StrCat("blob ", digest, " not found in ", Location()));
  }
  if (response.status != 200) return client_->AnswerError(what, response);
  absl::StatusOr<std::string> verified =
      VerifiedBlob(digest, std::move(response.body));
  if (!verified.ok()) {
    return absl::Status(
        verified.status().code(),
        absl::StrCat(verified.status().message(), " in ", Location()));
  }
  return verified;
}

std::string S3BlobStore::Location() const { return client_->Location(); }

}  // namespace transeg::store
