#include "server/server.h"

#include <cstdio>
#include <cstdlib>
#include <map>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/util/status_macros.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/models/model_catalog.h"
#include "server/models/model_directory.h"
#include "server/ops/auth.h"
#include "server/ops/call_limit.h"
#include "server/ops/metrics_http_server.h"
#include "server/ops/telemetry.h"
#include "server/rpc/labelling_service.h"
#include "server/rpc/propagation_job.h"
#include "server/rpc/segmentation_service.h"
#include "server/rpc/selection_job.h"

namespace transeg::server {

struct Server::State {
  ServerOptions options;
  // The store and the job board (declared before the runner, which uses
  // them until it is stopped).
  OpenedStore opened;
  store::Store* store = nullptr;
  ServerMetrics metrics;
  std::unique_ptr<ModelCatalog> models;
  // Declared before the services: their calls hold slots until the end.
  std::unique_ptr<CallLimit> batch_calls;
  std::unique_ptr<CallLimit> live_streams;
  // The background load of load_models_in_background; joined at the end.
  std::thread model_loader;
  std::unique_ptr<JobRunner> runner;
  std::unique_ptr<LabellingService> labelling;
  std::unique_ptr<SegmentationService> segmentation;
  std::unique_ptr<MetricsHttpServer> metrics_http;
  std::unique_ptr<grpc::Server> grpc_server;
  int port = 0;
  int metrics_port = 0;
  std::vector<std::string> service_names;

  absl::Mutex mu;
  bool shut_down ABSL_GUARDED_BY(mu) = false;

  // Marks each enabled service SERVING, except that SegmentationService and
  // the whole server ("") wait until the models are loaded.
  void ReportHealth() {
    grpc::HealthCheckServiceInterface* health =
        grpc_server->GetHealthCheckService();
    const bool models_loaded = models->loaded();
    for (const std::string& name : service_names) {
      const bool needs_models =
          name == v1::SegmentationService::service_full_name();
      health->SetServingStatus(name, models_loaded || !needs_models);
    }
    health->SetServingStatus("", models_loaded);
  }
};

Server::Server(std::unique_ptr<State> state) : state_(std::move(state)) {}

Server::~Server() {
  Shutdown(absl::Seconds(5));
  Wait();
}

absl::StatusOr<std::unique_ptr<Server>> Server::Start(
    const ServerOptions& options) {
  if (options.live_queue_frames < 1) {
    return absl::InvalidArgumentError(absl::StrCat("live_queue_frames is ",
                                                   options.live_queue_frames,
                                                   "; it must be >= 1"));
  }
  if (options.max_batch_calls < 0 || options.max_live_streams < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_batch_calls is ", options.max_batch_calls,
                     " and max_live_streams is ", options.max_live_streams,
                     "; each must be >= 0 (0: no cap)"));
  }
  if (options.max_frame_pixels < 1 ||
      options.max_frame_pixels > io::kMaxImagePixels) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_frame_pixels is ", options.max_frame_pixels,
                     "; it must be in 1 .. ", io::kMaxImagePixels));
  }
  auto state = std::make_unique<State>();
  state->options = options;
  // Bad TLS files or tokens stop the start before anything is opened.
  TRANSEG_ASSIGN_OR_RETURN(
      std::shared_ptr<grpc::ServerCredentials> credentials,
      ServerCredentialsFor(options.security, options.listen_address,
                           &state->metrics));
  TRANSEG_ASSIGN_OR_RETURN(
      state->opened,
      OpenConfiguredStore(options.store, options.data_dir,
                          {.max_frame_bytes = options.max_frame_bytes,
                           .max_frame_pixels = options.max_frame_pixels},
                          std::getenv));
  state->store = state->opened.store.get();

  if (!options.metrics_address.empty()) {
    TRANSEG_ASSIGN_OR_RETURN(
        state->metrics_http,
        MetricsHttpServer::Start(options.metrics_address,
                                 state->metrics.registry()));
    state->metrics_port = state->metrics_http->port();
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, credentials, &state->port);
  // Room for one maximal frame plus its other fields.
  const int64_t max_message_bytes = options.max_frame_bytes + (64 << 10);
  builder.SetMaxReceiveMessageSize(static_cast<int>(max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(max_message_bytes));
  // Both services use the models: SelectFrames (ViT descriptors) and
  // ExtractFeatures.
  // A directory that does not scan (missing, name clashes) fails the start
  // in either mode; loading the weights may take long.
  TRANSEG_RETURN_IF_ERROR(ScanModelDirectory(options.model_dir).status());
  state->models = std::make_unique<ModelCatalog>(options.model_dir,
                                                 options.before_model_load);
  if (!options.load_models_in_background) {
    TRANSEG_RETURN_IF_ERROR(state->models->Reload());
  }
  state->batch_calls =
      std::make_unique<CallLimit>("batch calls (SelectFrames, Propagate)",
                                  "--max_batch_calls", options.max_batch_calls);
  state->live_streams = std::make_unique<CallLimit>(
      "SegmentLive streams", "--max_live_streams", options.max_live_streams);
  // The jobs this replica runs: each on the model snapshot current when it
  // starts.
  {
    State* raw = state.get();
    auto run_with = [raw](auto run) {
      return [raw, run](JobContext& context) {
        return run(*raw->store, *raw->models->Current(), raw->metrics, context);
      };
    };
    state->runner = std::make_unique<JobRunner>(
        state->opened.jobs.get(), options.jobs,
        std::map<std::string, JobHandler>{
            {kPropagateJobKind, run_with(RunPropagationJob)},
            {kSelectJobKind, run_with(RunSelectionJob)}});
  }
  const JobService jobs{state->opened.jobs.get(), state->runner.get()};
  if (options.enable_labelling) {
    state->labelling = std::make_unique<LabellingService>(
        state->store, jobs, &state->metrics, state->batch_calls.get());
    builder.RegisterService(state->labelling.get());
    state->service_names.push_back(v1::LabellingService::service_full_name());
  }
  if (options.enable_segmentation) {
    SegmentLiveOptions live;
    live.queue_frames = options.live_queue_frames;
    live.max_frame_pixels = options.max_frame_pixels;
    state->segmentation = std::make_unique<SegmentationService>(
        state->store, state->models.get(), jobs, &state->metrics,
        state->batch_calls.get(), state->live_streams.get(), max_message_bytes,
        live);
    builder.RegisterService(state->segmentation.get());
    state->service_names.push_back(
        v1::SegmentationService::service_full_name());
  }
  std::vector<
      std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
      interceptors;
  // The methods labelled by name; any other path is "unknown". gRPC serves
  // health and reflection (v1alpha, the one 1.51 has) from its own code,
  // which need not link their descriptors into this binary: named here.
  std::vector<std::string> labelled = {
      "/grpc.health.v1.Health/Check", "/grpc.health.v1.Health/Watch",
      "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"};
  for (const std::string& service : state->service_names) {
    TRANSEG_ASSIGN_OR_RETURN(std::vector<std::string> paths,
                             MethodPaths(service));
    labelled.insert(labelled.end(), paths.begin(), paths.end());
  }
  interceptors.push_back(state->metrics.NewRpcInterceptorFactory(labelled));
  builder.experimental().SetInterceptorCreators(std::move(interceptors));

  state->grpc_server = builder.BuildAndStart();
  if (state->grpc_server == nullptr) {
    return absl::UnavailableError(absl::StrCat(
        "cannot listen on ", options.listen_address, " (address in use?)"));
  }
  state->runner->Start();
  state->ReportHealth();
  if (!state->models->loaded()) {
    State* raw = state.get();
    state->model_loader = std::thread([raw] {
      const absl::Status loaded = raw->models->Reload();
      if (!loaded.ok()) {
        std::fprintf(stderr, "transeg-server: models: %s\n",
                     loaded.ToString().c_str());
      }
      absl::MutexLock lock(&raw->mu);
      if (raw->shut_down) return;  // Health stays NOT_SERVING.
      raw->ReportHealth();
    });
  }
  return std::unique_ptr<Server>(new Server(std::move(state)));
}

int Server::port() const { return state_->port; }

std::string Server::target() const {
  const std::string& address = state_->options.listen_address;
  if (address.rfind("unix:", 0) == 0) return address;
  const size_t colon = address.rfind(':');
  std::string host = address.substr(0, colon);
  if (host.empty() || host == "0.0.0.0" || host == "[::]") host = "127.0.0.1";
  return absl::StrCat(host, ":", state_->port);
}

int Server::metrics_port() const { return state_->metrics_port; }

const std::string& Server::store_description() const {
  return state_->opened.description;
}

void Server::Shutdown(absl::Duration drain) {
  {
    absl::MutexLock lock(&state_->mu);
    if (state_->shut_down) return;
    state_->shut_down = true;
  }
  // Load balancers and health probes see NOT_SERVING before calls are refused.
  grpc::HealthCheckServiceInterface* health =
      state_->grpc_server->GetHealthCheckService();
  health->SetServingStatus(false);
  state_->grpc_server->Shutdown(absl::ToChronoTime(absl::Now() + drain));
  // No call is left to follow the jobs: stop running them here, leaving the
  // unfinished ones to the other replicas.
  state_->runner->Stop();
}

absl::Status Server::ReloadModels() { return state_->models->Reload(); }

void Server::Wait() {
  state_->grpc_server->Wait();
  // A load still running finishes first: it touches the catalog and the
  // health service, which the state owns.
  if (state_->model_loader.joinable()) state_->model_loader.join();
}

}  // namespace transeg::server
