// File: server/server.h
//
// The transeg gRPC server: LabellingService and SegmentationService over one
// Store, with grpc.health.v1, server reflection and a Prometheus /metrics
// endpoint on its own HTTP port (MetricsHttpServer). Used by transeg-server
// (main.cc) and, in-process, by the `transeg` CLI's embedded mode.
#ifndef TRANSEG_SERVER_SERVER_H_
#define TRANSEG_SERVER_SERVER_H_

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "core/io/image.h"
#include "server/jobs/job_runner.h"
#include "server/ops/auth.h"
#include "server/store_config.h"

namespace transeg::server {

struct ServerOptions {
  // gRPC listen address: "host:port" (port 0 picks a free one) or
  // "unix:/path/to/socket".
  std::string listen_address = "127.0.0.1:50051";
  // Prometheus HTTP address "host:port" (port 0 picks a free one); empty
  // disables the /metrics endpoint.
  std::string metrics_address = "127.0.0.1:9464";
  // Directory of the embedded store (database + blobs), used when
  // store.store is empty.
  std::filesystem::path data_dir;
  // Where the state lives otherwise: PostgreSQL + a bucket shared by
  // replicas (server/store_config.h, docs/deploy.md).
  StoreConfig store;
  // This replica's name and its share of the jobs (Propagate, SelectFrames;
  // docs/jobs.md).
  JobRunnerOptions jobs;
  // Directory of ViT weight files: each <name>.safetensors or <name>.pth in
  // it is the model <name>, loaded at start. Empty: only the builtin
  // extractor.
  std::filesystem::path model_dir;
  // Which services to register.
  bool enable_labelling = true;
  bool enable_segmentation = true;
  // Largest encoded frame accepted, in bytes. The gRPC receive limit is set
  // a little above it, so frames up to this size get a precise error from
  // the store and larger messages RESOURCE_EXHAUSTED from gRPC. Default 32 MiB.
  int64_t max_frame_bytes = int64_t{32} << 20;
  // Most pixels a frame may declare (uploads, SegmentLive, ExtractFeatures),
  // checked from its header before decoding; in 1 .. io::kMaxImagePixels.
  // Default io::kDefaultMaxFramePixels (2^25, room for 8K UHD).
  int64_t max_frame_pixels = io::kDefaultMaxFramePixels;
  // SegmentLive's back-pressure bound: frames of one call read but not yet
  // segmented, at most (SegmentLiveOptions::queue_frames), >= 1.
  int live_queue_frames = 4;
  // Caps on calls running at once (server/ops/call_limit.h); a call beyond one
  // is RESOURCE_EXHAUSTED. 0: no cap. Batch calls (SelectFrames and
  // Propagate together) each work through whole sequences on a thread of
  // their own, so a few at a time keep the cores busy and the memory
  // bounded; a live stream holds a thread for as long as it lasts.
  int max_batch_calls = 4;
  int max_live_streams = 64;
  // false: Start loads every model of model_dir and fails on the first that
  // does not load or pass its self-check. true (transeg-server): Start
  // returns at once; segmentation and "" report NOT_SERVING until the models
  // are loaded, a ViT asked for meanwhile is UNAVAILABLE, and a model that
  // fails is left out (ListModels says why).
  bool load_models_in_background = false;
  // Called with each weights file before it is loaded (tests hold a load
  // with it); empty: nothing.
  std::function<void(const std::filesystem::path&)> before_model_load;
  // Transport security and tokens (server/ops/auth.h, docs/security.md).
  SecurityOptions security;
};

class Server {
 public:
  // Opens the store, loads the models of model_dir (both services use
  // them), binds both ports, starts serving and marks the enabled services
  // SERVING.
  // Errors: INVALID_ARGUMENT for live_queue_frames < 1, negative call caps,
  // bad security options (TLS files, tokens file, tokens without TLS; see
  // ServerCredentialsFor in server/ops/auth.h); what opening the store returns;
  // what ScanModelDirectory and, unless load_models_in_background,
  // ModelCatalog::Reload return (the failing file named); UNAVAILABLE when
  // an address cannot be bound.
  static absl::StatusOr<std::unique_ptr<Server>> Start(
      const ServerOptions& options);

  // Shuts down (with a 5 s drain) if still running.
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // The bound gRPC port (0 for a unix socket).
  int port() const;
  // "host:port" clients can dial (or the unix: address as given).
  std::string target() const;
  // The bound metrics port, 0 when metrics are disabled.
  int metrics_port() const;
  // Where the state lives, for the start line (never a password).
  const std::string& store_description() const;

  // Graceful shutdown: health NOT_SERVING, stop accepting calls, let calls in
  // flight finish until `drain` has passed, then cancel the rest; then stop
  // the job runner, handing its unfinished jobs back to the board.
  // Idempotent; thread-safe.
  void Shutdown(absl::Duration drain);

  // Rescans model_dir and serves its active versions (ModelCatalog::Reload;
  // transeg-server calls it on SIGHUP). Errors: those of Reload.
  absl::Status ReloadModels();

  // Blocks until Shutdown has completed.
  void Wait();

 private:
  struct State;
  explicit Server(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_SERVER_H_
