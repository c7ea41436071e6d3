// transeg-server: the LabellingService and SegmentationService over the
// embedded store. Flags are read here only and become ServerOptions.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "core/io/image.h"
#include "core/store/store_copy.h"
#include "server/ops/signal_watcher.h"
#include "server/server.h"
#include "server/store_config.h"

ABSL_FLAG(
    std::string, listen, "127.0.0.1:50051",
    "gRPC listen address, host:port or unix:/path (port 0 picks a free port)");
ABSL_FLAG(std::string, metrics_listen, "127.0.0.1:9464",
          "Prometheus metrics HTTP address host:port; empty disables metrics");
ABSL_FLAG(std::string, data_dir, "",
          "Embedded store directory, used when --store is empty (default: "
          "$XDG_DATA_HOME/transeg)");
ABSL_FLAG(std::string, store, "",
          "Where the state lives: sqlite:DIR (the embedded store; default "
          "sqlite:<--data_dir>) or a PostgreSQL URI "
          "postgres://USER@HOST:PORT/DB shared by replicas, with --blobs; "
          "the password from PGPASSWORD or PGPASSFILE (docs/deploy.md)");
ABSL_FLAG(std::string, blobs, "",
          "With a PostgreSQL --store: where frame and mask bytes live, "
          "s3://BUCKET[/PREFIX] or file:DIR");
ABSL_FLAG(std::string, s3_endpoint, "",
          "S3 endpoint URL (default: $AWS_ENDPOINT_URL_S3, $AWS_ENDPOINT_URL, "
          "else https://s3.REGION.amazonaws.com)");
ABSL_FLAG(std::string, s3_region, "",
          "S3 region (default: $AWS_REGION, $AWS_DEFAULT_REGION, else "
          "us-east-1)");
ABSL_FLAG(std::string, s3_credentials_file, "",
          "AWS shared-credentials file ([default] or [$AWS_PROFILE] section); "
          "default: the keys in $AWS_ACCESS_KEY_ID, $AWS_SECRET_ACCESS_KEY "
          "(and $AWS_SESSION_TOKEN)");
ABSL_FLAG(std::string, replica_id, "",
          "This server's name among replicas: job ownership, ListModels "
          "(default: $HOSTNAME, the pod name, else HOST:PID); must be unique "
          "among the replicas");
ABSL_FLAG(int32_t, job_workers, 2,
          "Propagate and SelectFrames jobs this replica runs at once (0: "
          "none; it still serves and follows the jobs others run)");
ABSL_FLAG(double, job_lease_seconds, 15,
          "A replica that dies leaves its jobs to the others this long after "
          "its last lease renewal");
ABSL_FLAG(std::string, migrate_store, "",
          "Copy everything of this store (sqlite:DIR) into --store/--blobs, "
          "then exit; re-run to finish an interrupted copy");
ABSL_FLAG(std::string, model_dir, "",
          "Directory of ViT weights: <name>.safetensors|.pth, or versioned "
          "<name>/<version>/ folders (docs/model-formats.md); loaded in the "
          "background, reloaded on SIGHUP; empty: the builtin extractor only");
ABSL_FLAG(std::string, services, "labelling,segmentation",
          "Comma-separated services to enable: labelling, segmentation");
ABSL_FLAG(int64_t, max_frame_bytes, int64_t{32} << 20,
          "Largest encoded frame accepted, bytes");
ABSL_FLAG(int64_t, max_frame_pixels, transeg::io::kDefaultMaxFramePixels,
          "Most pixels (width x height) a frame may declare, checked before "
          "decoding: uploads, SegmentLive and ExtractFeatures; default 2^25, "
          "room for 8K UHD; at most 2^27");
ABSL_FLAG(std::string, tls_cert, "",
          "PEM server certificate chain; with --tls_key turns TLS on");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls_cert");
ABSL_FLAG(std::string, tls_client_ca, "",
          "PEM CA of client certificates: clients must present one it signed "
          "(mTLS; needs --tls_cert)");
ABSL_FLAG(std::string, auth_config, "",
          "JSON tokens file (name, sha256 of the token, roles): every RPC but "
          "health and reflection needs a bearer token; needs TLS unless "
          "--listen is unix: (docs/security.md)");
ABSL_FLAG(int32_t, live_queue_frames, 4,
          "SegmentLive: frames of one call held between reading and the end "
          "of their segmentation, at most (back-pressure bound, >= 1)");
ABSL_FLAG(int32_t, max_batch_calls, 4,
          "SelectFrames and Propagate calls running at once, at most; more "
          "are refused RESOURCE_EXHAUSTED (0: no cap)");
ABSL_FLAG(int32_t, max_live_streams, 64,
          "SegmentLive streams open at once, at most; more are refused "
          "RESOURCE_EXHAUSTED (0: no cap)");
ABSL_FLAG(double, shutdown_grace_seconds, 10.0,
          "On SIGTERM/SIGINT, how long calls in flight may finish before "
          "cancellation");

namespace {

std::string DefaultDataDir() {
  if (const char* xdg = std::getenv("XDG_DATA_HOME");
      xdg != nullptr && *xdg != '\0') {
    return std::string(xdg) + "/transeg";
  }
  const char* home = std::getenv("HOME");
  return std::string(home != nullptr ? home : ".") + "/.local/share/transeg";
}

// --migrate_store=FROM: copies FROM into the store of `options`; the exit
// status of main.
int MigrateStore(const std::string& from,
                 const transeg::server::ServerOptions& options) {
  const transeg::server::UploadLimits limits{
      .max_frame_bytes = options.max_frame_bytes,
      .max_frame_pixels = options.max_frame_pixels};
  transeg::server::StoreConfig source_config;
  source_config.store = from;
  absl::StatusOr<transeg::server::OpenedStore> source =
      transeg::server::OpenConfiguredStore(source_config, "", limits,
                                           std::getenv);
  absl::StatusOr<transeg::server::OpenedStore> target =
      source.ok() ? transeg::server::OpenConfiguredStore(
                        options.store, options.data_dir, limits, std::getenv)
                  : source.status();
  if (!target.ok()) {
    std::fprintf(stderr, "transeg-server: --migrate_store: %s\n",
                 target.status().ToString().c_str());
    return 1;
  }
  std::fprintf(stderr, "transeg-server: copying %s into %s\n",
               source->description.c_str(), target->description.c_str());
  absl::StatusOr<transeg::store::StoreCopyCounts> counts =
      transeg::store::CopyStore(
          *source->store, *target->store,
          [](const std::string& sequence,
             const transeg::store::StoreCopyCounts& c) {
            std::fprintf(stderr,
                         "transeg-server: %s copied (%lld sequences, %lld "
                         "frames new, %lld there already)\n",
                         sequence.c_str(), static_cast<long long>(c.sequences),
                         static_cast<long long>(c.frames_copied),
                         static_cast<long long>(c.frames_skipped));
          });
  if (!counts.ok()) {
    std::fprintf(stderr, "transeg-server: --migrate_store: %s\n",
                 counts.status().ToString().c_str());
    return 1;
  }
  std::fprintf(stderr,
               "transeg-server: copied %lld sequences: %lld frames and %lld "
               "masks new (%lld bytes), %lld frames and %lld masks there "
               "already, %lld picks\n",
               static_cast<long long>(counts->sequences),
               static_cast<long long>(counts->frames_copied),
               static_cast<long long>(counts->masks_copied),
               static_cast<long long>(counts->bytes_copied),
               static_cast<long long>(counts->frames_skipped),
               static_cast<long long>(counts->masks_skipped),
               static_cast<long long>(counts->picks));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "transeg-server --listen HOST:PORT --data_dir DIR");
  absl::ParseCommandLine(argc, argv);

  transeg::server::ServerOptions options;
  options.listen_address = absl::GetFlag(FLAGS_listen);
  options.metrics_address = absl::GetFlag(FLAGS_metrics_listen);
  options.data_dir = absl::GetFlag(FLAGS_data_dir).empty()
                         ? DefaultDataDir()
                         : absl::GetFlag(FLAGS_data_dir);
  options.store.store = absl::GetFlag(FLAGS_store);
  options.store.blobs = absl::GetFlag(FLAGS_blobs);
  options.store.s3_endpoint = absl::GetFlag(FLAGS_s3_endpoint);
  options.store.s3_region = absl::GetFlag(FLAGS_s3_region);
  options.store.s3_credentials_file = absl::GetFlag(FLAGS_s3_credentials_file);
  options.jobs.replica_id = absl::GetFlag(FLAGS_replica_id);
  if (options.jobs.replica_id.empty()) {
    // Kubernetes sets HOSTNAME to the pod name, unique among the replicas;
    // elsewhere the host name and the process id keep two servers on one
    // host apart.
    const char* pod = std::getenv("HOSTNAME");
    char host[256] = {};
    if (pod != nullptr && *pod != '\0') {
      options.jobs.replica_id = pod;
    } else {
      if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') {
        std::snprintf(host, sizeof(host), "transeg-server");
      }
      options.jobs.replica_id = absl::StrCat(host, ":", ::getpid());
    }
  }
  options.jobs.workers = absl::GetFlag(FLAGS_job_workers);
  options.jobs.lease = absl::Seconds(absl::GetFlag(FLAGS_job_lease_seconds));
  options.model_dir = absl::GetFlag(FLAGS_model_dir);
  options.max_frame_bytes = absl::GetFlag(FLAGS_max_frame_bytes);
  options.max_frame_pixels = absl::GetFlag(FLAGS_max_frame_pixels);
  options.live_queue_frames = absl::GetFlag(FLAGS_live_queue_frames);
  options.max_batch_calls = absl::GetFlag(FLAGS_max_batch_calls);
  options.max_live_streams = absl::GetFlag(FLAGS_max_live_streams);
  options.security.tls_cert_file = absl::GetFlag(FLAGS_tls_cert);
  options.security.tls_key_file = absl::GetFlag(FLAGS_tls_key);
  options.security.tls_client_ca_file = absl::GetFlag(FLAGS_tls_client_ca);
  options.security.auth_config_file = absl::GetFlag(FLAGS_auth_config);
  // Listen at once; health says NOT_SERVING until the models are loaded.
  options.load_models_in_background = true;
  options.enable_labelling = false;
  options.enable_segmentation = false;
  for (absl::string_view name :
       absl::StrSplit(absl::GetFlag(FLAGS_services), ',')) {
    if (name == "labelling") {
      options.enable_labelling = true;
    } else if (name == "segmentation") {
      options.enable_segmentation = true;
    } else {
      std::fprintf(stderr,
                   "transeg-server: unknown service '%s' in --services\n",
                   std::string(name).c_str());
      return 2;
    }
  }

  if (!absl::GetFlag(FLAGS_migrate_store).empty()) {
    return MigrateStore(absl::GetFlag(FLAGS_migrate_store), options);
  }

  absl::StatusOr<std::unique_ptr<transeg::server::Server>> server =
      transeg::server::Server::Start(options);
  if (!server.ok()) {
    std::fprintf(stderr, "transeg-server: %s\n",
                 server.status().ToString().c_str());
    return 1;
  }
  // The address as bound (the port filled in), then the one a client on
  // this host dials: 0.0.0.0 listens on every interface, it is no target.
  const std::string& listen = options.listen_address;
  const std::string bound =
      listen.rfind("unix:", 0) == 0
          ? listen
          : absl::StrCat(listen.substr(0, listen.rfind(':')), ":",
                         (*server)->port());
  std::fprintf(stderr,
               "transeg-server: listening on %s, serving on %s (metrics port "
               "%d), replica %s, state in %s\n",
               bound.c_str(), (*server)->target().c_str(),
               (*server)->metrics_port(), options.jobs.replica_id.c_str(),
               (*server)->store_description().c_str());
  // SIGHUP reloads the model directory (hot reload); SIGTERM and SIGINT
  // drain and stop. Until the watcher is installed (the server has served
  // nothing yet), a signal keeps its default action.
  transeg::server::Server* const running = server->get();
  const absl::Duration grace =
      absl::Seconds(absl::GetFlag(FLAGS_shutdown_grace_seconds));
  auto drain = [running, grace](int signal) {
    std::fprintf(stderr, "transeg-server: signal %d, draining (up to %.1f s)\n",
                 signal, absl::ToDoubleSeconds(grace));
    running->Shutdown(grace);
  };
  absl::StatusOr<std::unique_ptr<transeg::server::SignalWatcher>> watcher =
      transeg::server::SignalWatcher::Start(
          {{SIGHUP,
            [running](int) {
              const absl::Status reloaded = running->ReloadModels();
              std::fprintf(stderr,
                           "transeg-server: SIGHUP, models reloaded: %s\n",
                           reloaded.ToString().c_str());
            }},
           {SIGTERM, drain},
           {SIGINT, drain}});
  if (!watcher.ok()) {
    std::fprintf(stderr, "transeg-server: %s\n",
                 watcher.status().ToString().c_str());
    running->Shutdown(absl::ZeroDuration());
    running->Wait();
    return 1;
  }
  running->Wait();
  // Stopped by a signal: the watcher is idle again, so this is prompt.
  watcher->reset();
  std::fprintf(stderr, "transeg-server: stopped\n");
  return 0;
}
