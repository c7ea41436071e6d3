// File: server/rpc/segmentation_service.h
//
// transeg.v1.SegmentationService: a thin translator between the wire API and
// core. Implemented: Score over uploaded pairs (core/eval: one confusion
// matrix for mIoU, the DAVIS semi-supervised protocol for J&F,
// server/jobs/stored_scoring.h) and
// ExtractFeatures (core/vit, core/features, through the ServedModels);
// SegmentLive (server/rpc/segment_live_reactor.h: a stored reference set as
// context, bounded queues); Propagate (a job: server/rpc/propagation_job.h,
// streamed by server/rpc/job_stream_reactor.h: a worker thread, results stored
// then streamed through a bounded queue) and GetSegmentation
// (server/rpc/get_segmentation_reactor.h); Score of a stored sequence (its
// predictions against its ground truth, scored as pairs).
#ifndef TRANSEG_SERVER_RPC_SEGMENTATION_SERVICE_H_
#define TRANSEG_SERVER_RPC_SEGMENTATION_SERVICE_H_

#include <cstdint>

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/models/model_catalog.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/job_stream_reactor.h"
#include "server/rpc/segment_live_reactor.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class SegmentationService final
    : public v1::SegmentationService::CallbackService {
 public:
  // `store`, `models`, `jobs` (where Propagate jobs run; its runner names
  // the replica in ListModels), `metrics` and the caps (`batch_calls`,
  // shared with SelectFrames, for Propagate; `live_streams` for
  // SegmentLive) are not owned and must outlive the service.
  // `max_response_bytes` is the server's send limit: larger feature replies are
  // refused with a message saying so. `live` configures every SegmentLive call;
  // its max_frame_pixels bounds ExtractFeatures' images too.
  SegmentationService(store::Store* store, ModelCatalog* models,
                      JobService jobs, ServerMetrics* metrics,
                      CallLimit* batch_calls, CallLimit* live_streams,
                      int64_t max_response_bytes,
                      const SegmentLiveOptions& live = {})
      : store_(store),
        models_(models),
        jobs_(jobs),
        metrics_(metrics),
        batch_calls_(batch_calls),
        live_streams_(live_streams),
        max_response_bytes_(max_response_bytes),
        live_(live) {}

  // The models served (ModelCatalog::States of the current snapshot).
  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* context,
                                       const v1::ListModelsRequest* request,
                                       v1::ModelList* response) override;
  // Hot reload (ModelCatalog::Reload); the reply lists the models after it.
  // The weights load on this call's thread: reloads are rare admin calls.
  grpc::ServerUnaryReactor* ReloadModels(grpc::CallbackServerContext* context,
                                         const v1::ReloadModelsRequest* request,
                                         v1::ModelList* response) override;

  // Segments a robot's frames in order from a stored reference set; the
  // protocol and its errors are in server/rpc/segment_live_reactor.h.
  grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>* SegmentLive(
      grpc::CallbackServerContext* context) override;

  // Features of one image from the named model. Errors: NOT_FOUND for an
  // unknown model (the available ones listed); INVALID_ARGUMENT for an
  // undecodable image, a resize with only one side or a negative side, an
  // image smaller than a patch, an image above the pixel limit, or
  // attention asked of the builtin extractor;
  // RESOURCE_EXHAUSTED when the reply would exceed max_response_bytes.
  grpc::ServerUnaryReactor* ExtractFeatures(
      grpc::CallbackServerContext* context,
      const v1::ExtractFeaturesRequest* request,
      v1::ExtractFeaturesResponse* response) override;

  // Propagates a stored sequence's annotations to all its frames on a
  // worker thread, storing and streaming each frame's result; the protocol
  // and its errors are in server/rpc/propagation_job.h and
  // segmentation.proto.
  grpc::ServerWriteReactor<v1::FrameSegmentation>* Propagate(
      grpc::CallbackServerContext* context,
      const v1::PropagateRequest* request) override;

  // Streams the stored predictions of a sequence in index order
  // (server/rpc/get_segmentation_reactor.h).
  grpc::ServerWriteReactor<v1::FrameSegmentation>* GetSegmentation(
      grpc::CallbackServerContext* context,
      const v1::GetSegmentationRequest* request) override;

  // Scores the request's pairs, or a stored sequence's predictions against
  // its ground truth over the frames holding both (turned into pairs and
  // scored as pairs). Errors: INVALID_ARGUMENT for no pairs, an unknown
  // ontology name, or a pair whose maps do not decode or check (ToLabelIds)
  // or do not score (the message names the pair); for a sequence, NOT_FOUND
  // when unknown and FAILED_PRECONDITION when it has no predictions, no
  // ground truth, no frame with both, or masks of different ontologies and
  // none given.
  grpc::ServerUnaryReactor* Score(grpc::CallbackServerContext* context,
                                  const v1::ScoreRequest* request,
                                  v1::ScoreReport* response) override;

 private:
  absl::Status Features(const v1::ExtractFeaturesRequest& request,
                        v1::ExtractFeaturesResponse* out) const;
  // Score's translation: server/jobs/stored_scoring.h's ScorePairs over
  // the request's pairs, or ScoreStoredSequence over request.sequence_id().
  absl::Status ScoreImpl(const v1::ScoreRequest& request,
                         v1::ScoreReport* out) const;

  store::Store* const store_;
  ModelCatalog* const models_;
  const JobService jobs_;
  ServerMetrics* const metrics_;
  CallLimit* const batch_calls_;
  CallLimit* const live_streams_;
  const int64_t max_response_bytes_;
  const SegmentLiveOptions live_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SEGMENTATION_SERVICE_H_
