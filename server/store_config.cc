#include "server/store_config.h"

#include <map>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/io/file.h"
#include "core/store/file_blob_store.h"
#include "core/store/postgres_job_board.h"
#include "core/store/postgres_store.h"
#include "core/store/sqlite_store.h"
#include "core/store/store_location.h"
#include "core/util/status_macros.h"

namespace transeg::server {
namespace {

// The first of `names` set (and not empty) in the environment, or "".
std::string FirstSet(const EnvironmentLookup& env,
                     std::initializer_list<const char*> names) {
  for (const char* name : names) {
    const char* value = env(name);
    if (value != nullptr && *value != '\0') return value;
  }
  return "";
}

// The keys of section `profile` of an AWS shared-credentials file.
absl::StatusOr<std::map<std::string, std::string>> ReadCredentialsSection(
    const std::filesystem::path& file, const std::string& profile) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string text, io::ReadFileBytes(file));
  std::map<std::string, std::string> keys;
  bool in_section = false;
  bool found = false;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#' || line[0] == ';') continue;
    if (line.front() == '[' && line.back() == ']') {
      in_section = absl::StripAsciiWhitespace(
                       line.substr(1, line.size() - 2)) == profile;
      found = found || in_section;
      continue;
    }
    if (!in_section) continue;
    const size_t eq = line.find('=');
    if (eq == absl::string_view::npos) continue;
    keys[std::string(absl::StripAsciiWhitespace(line.substr(0, eq)))] =
        std::string(absl::StripAsciiWhitespace(line.substr(eq + 1)));
  }
  if (!found) {
    return absl::InvalidArgumentError(absl::StrCat("--s3_credentials_file ",
                                                   file.string(), " has no [",
                                                   profile, "] section"));
  }
  return keys;
}

}  // namespace

absl::StatusOr<store::S3Options> ResolveS3Options(
    const StoreConfig& config, const std::string& bucket,
    const std::string& prefix, const EnvironmentLookup& env) {
  store::S3Options options;
  options.bucket = bucket;
  options.key_prefix = prefix;
  options.region = !config.s3_region.empty()
                       ? config.s3_region
                       : FirstSet(env, {"AWS_REGION", "AWS_DEFAULT_REGION"});
  if (options.region.empty()) options.region = "us-east-1";
  options.endpoint =
      !config.s3_endpoint.empty()
          ? config.s3_endpoint
          : FirstSet(env, {"AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL"});
  if (options.endpoint.empty()) {
    options.endpoint =
        absl::StrCat("https://s3.", options.region, ".amazonaws.com");
  }
  if (!config.s3_credentials_file.empty()) {
    std::string profile = FirstSet(env, {"AWS_PROFILE"});
    if (profile.empty()) profile = "default";
    TRANSEG_ASSIGN_OR_RETURN(
        auto keys, ReadCredentialsSection(config.s3_credentials_file, profile));
    for (const char* required :
         {"aws_access_key_id", "aws_secret_access_key"}) {
      if (keys[required].empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--s3_credentials_file ", config.s3_credentials_file.string(),
            ": [", profile, "] has no ", required));
      }
    }
    options.access_key_id = keys["aws_access_key_id"];
    options.secret_access_key = keys["aws_secret_access_key"];
    options.session_token = keys["aws_session_token"];
    return options;
  }
  options.access_key_id = FirstSet(env, {"AWS_ACCESS_KEY_ID"});
  options.secret_access_key = FirstSet(env, {"AWS_SECRET_ACCESS_KEY"});
  options.session_token = FirstSet(env, {"AWS_SESSION_TOKEN"});
  if (options.access_key_id.empty() || options.secret_access_key.empty()) {
    return absl::InvalidArgumentError(
        "--blobs s3://: no S3 keys: set AWS_ACCESS_KEY_ID and "
        "AWS_SECRET_ACCESS_KEY, or --s3_credentials_file");
  }
  return options;
}

absl::StatusOr<OpenedStore> OpenConfiguredStore(
    const StoreConfig& config, const std::filesystem::path& data_dir,
    const UploadLimits& limits, const EnvironmentLookup& env) {
  TRANSEG_ASSIGN_OR_RETURN(
      const store::StoreLocation location,
      store::ParseStoreLocation(config.store.empty()
                                    ? absl::StrCat("sqlite:", data_dir.string())
                                    : config.store));
  OpenedStore opened;
  if (location.kind == store::StoreLocation::Kind::kSqlite) {
    if (!config.blobs.empty()) {
      return absl::InvalidArgumentError(
          "--blobs is for a PostgreSQL --store; the embedded store keeps its "
          "blobs in its directory");
    }
    TRANSEG_ASSIGN_OR_RETURN(
        opened.store,
        store::OpenSqliteStore({.data_dir = location.sqlite_dir,
                                .max_frame_bytes = limits.max_frame_bytes,
                                .max_frame_pixels = limits.max_frame_pixels}));
    opened.jobs = store::NewMemoryJobBoard();
    opened.description = location.Redacted();
    return opened;
  }

  if (config.blobs.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--store ", location.Redacted(),
        " needs --blobs s3://BUCKET[/PREFIX] (or file:DIR on one machine)"));
  }
  TRANSEG_ASSIGN_OR_RETURN(const store::BlobLocation blobs_at,
                           store::ParseBlobLocation(config.blobs));
  std::shared_ptr<store::BlobStore> blobs;
  if (blobs_at.kind == store::BlobLocation::Kind::kFile) {
    TRANSEG_ASSIGN_OR_RETURN(blobs, store::FileBlobStore::Open(blobs_at.dir));
  } else {
    TRANSEG_ASSIGN_OR_RETURN(
        const store::S3Options s3,
        ResolveS3Options(config, blobs_at.bucket, blobs_at.prefix, env));
    TRANSEG_ASSIGN_OR_RETURN(blobs, store::S3BlobStore::Open(s3));
  }
  const std::string blobs_where = blobs->Location();
  TRANSEG_ASSIGN_OR_RETURN(
      opened.store,
      store::OpenPostgresStore({.conninfo = location.postgres_uri,
                                .blobs = std::move(blobs),
                                .max_frame_bytes = limits.max_frame_bytes,
                                .max_frame_pixels = limits.max_frame_pixels}));
  TRANSEG_ASSIGN_OR_RETURN(
      opened.jobs,
      store::OpenPostgresJobBoard({.conninfo = location.postgres_uri}));
  opened.description =
      absl::StrCat(location.Redacted(), " with blobs in ", blobs_where);
  opened.shared = true;
  return opened;
}

}  // namespace transeg::server
