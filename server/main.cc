// transeg-server: the LabellingService and SegmentationService over the
// embedded store. Flags are read here only and become ServerOptions.
#include <signal.h>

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
#include "server/server.h"
#include "server/ops/signal_watcher.h"

ABSL_FLAG(
    std::string, listen, "127.0.0.1:50051",
    "gRPC listen address, host:port or unix:/path (port 0 picks a free port)");
ABSL_FLAG(std::string, metrics_listen, "127.0.0.1:9464",
          "Prometheus metrics HTTP address host:port; empty disables metrics");
ABSL_FLAG(std::string, data_dir, "",
          "Store directory (default: $XDG_DATA_HOME/transeg)");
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
               "%d), data in %s\n",
               bound.c_str(), (*server)->target().c_str(),
               (*server)->metrics_port(), options.data_dir.c_str());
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
