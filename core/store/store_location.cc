#include "core/store/store_location.h"

#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace transeg::store {
namespace {

constexpr absl::string_view kSqliteScheme = "sqlite:";
constexpr absl::string_view kFileScheme = "file:";
constexpr absl::string_view kS3Scheme = "s3://";

bool IsPostgresUri(absl::string_view spec) {
  return absl::StartsWith(spec, "postgres://") ||
         absl::StartsWith(spec, "postgresql://");
}

// S3's bucket naming rules (the subset every S3-compatible store accepts).
bool IsBucketName(absl::string_view name) {
  if (name.size() < 3 || name.size() > 63) return false;
  auto alnum = [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9');
  };
  for (char c : name) {
    if (!alnum(c) && c != '.' && c != '-') return false;
  }
  return alnum(name.front()) && alnum(name.back());
}

}  // namespace

std::string RedactPostgresUri(absl::string_view uri) {
  std::string out(uri);
  // Userinfo: scheme://user:password@host...
  const size_t scheme_end = out.find("://");
  if (scheme_end != std::string::npos) {
    const size_t authority = scheme_end + 3;
    const size_t path = out.find_first_of("/?", authority);
    const size_t at =
        out.rfind('@', path == std::string::npos ? out.size() : path);
    if (at != std::string::npos && at >= authority) {
      const size_t colon = out.find(':', authority);
      if (colon != std::string::npos && colon < at) {
        out.replace(colon + 1, at - colon - 1, "***");
      }
    }
  }
  // Query: ...?password=secret&...
  const size_t query = out.find('?');
  if (query != std::string::npos) {
    std::vector<std::string> parameters =
        absl::StrSplit(out.substr(query + 1), '&');
    for (std::string& p : parameters) {
      if (absl::StartsWith(p, "password=")) p = "password=***";
    }
    out =
        absl::StrCat(out.substr(0, query + 1), absl::StrJoin(parameters, "&"));
  }
  return out;
}

std::string StoreLocation::Redacted() const {
  return kind == Kind::kSqlite
             ? absl::StrCat(kSqliteScheme, sqlite_dir.string())
             : RedactPostgresUri(postgres_uri);
}

std::string BlobLocation::ToString() const {
  return kind == Kind::kFile ? absl::StrCat(kFileScheme, dir.string())
                             : absl::StrCat(kS3Scheme, bucket, "/", prefix);
}

absl::StatusOr<StoreLocation> ParseStoreLocation(absl::string_view spec) {
  StoreLocation location;
  if (absl::StartsWith(spec, kSqliteScheme)) {
    location.kind = StoreLocation::Kind::kSqlite;
    location.sqlite_dir = std::string(spec.substr(kSqliteScheme.size()));
    if (location.sqlite_dir.empty()) {
      return absl::InvalidArgumentError(
          "--store sqlite: needs a directory (sqlite:DIR)");
    }
    return location;
  }
  if (IsPostgresUri(spec)) {
    location.kind = StoreLocation::Kind::kPostgres;
    location.postgres_uri = std::string(spec);
    const absl::string_view rest = spec.substr(spec.find("://") + 3);
    const size_t path = rest.find('/');
    const absl::string_view authority = rest.substr(0, path);
    const absl::string_view host = authority.substr(authority.rfind('@') + 1);
    const absl::string_view database =
        path == absl::string_view::npos
            ? absl::string_view()
            : rest.substr(path + 1, rest.find('?', path) - path - 1);
    if (host.empty() || database.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--store ", location.Redacted(),
                       ": a PostgreSQL URI needs a host and a database "
                       "(postgres://USER@HOST:PORT/DB)"));
    }
    return location;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "--store '", absl::StrContains(spec, "@") ? "(redacted)" : spec,
      "' is neither sqlite:DIR nor postgres://USER@HOST:PORT/DB"));
}

absl::StatusOr<BlobLocation> ParseBlobLocation(absl::string_view spec) {
  BlobLocation location;
  if (absl::StartsWith(spec, kFileScheme)) {
    location.kind = BlobLocation::Kind::kFile;
    location.dir = std::string(spec.substr(kFileScheme.size()));
    if (location.dir.empty()) {
      return absl::InvalidArgumentError(
          "--blobs file: needs a directory (file:DIR)");
    }
    return location;
  }
  if (absl::StartsWith(spec, kS3Scheme)) {
    location.kind = BlobLocation::Kind::kS3;
    const absl::string_view rest = spec.substr(kS3Scheme.size());
    const size_t slash = rest.find('/');
    location.bucket = std::string(rest.substr(0, slash));
    if (slash != absl::string_view::npos) {
      location.prefix = std::string(rest.substr(slash + 1));
      if (!location.prefix.empty() && location.prefix.back() != '/') {
        location.prefix += '/';
      }
    }
    if (!IsBucketName(location.bucket)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--blobs ", spec, ": '", location.bucket,
          "' is not a bucket name (3-63 of [a-z0-9.-], starting and ending "
          "with a letter or digit)"));
    }
    return location;
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "--blobs '", spec, "' is neither s3://BUCKET[/PREFIX] nor file:DIR"));
}

}  // namespace transeg::store
