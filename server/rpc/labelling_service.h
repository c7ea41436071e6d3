// File: server/rpc/labelling_service.h
//
// transeg.v1.LabellingService: a thin translator between the wire API and
// core/store. Every handler converts the request, calls core, converts the
// answer back and maps the absl::Status with ToGrpcStatus.
// Implemented: UploadSequence, ListSequences, GetSequence, GetFrames,
// SubmitMasks, SelectFrames (a job: server/rpc/selection_job.h, streamed by
// server/rpc/job_stream_reactor.h),
// GetAnnotationStatus.
#ifndef TRANSEG_SERVER_RPC_LABELLING_SERVICE_H_
#define TRANSEG_SERVER_RPC_LABELLING_SERVICE_H_

#include "core/store/store.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/rpc/job_stream_reactor.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class LabellingService final : public v1::LabellingService::CallbackService {
 public:
  // `store`, `jobs` (where SelectFrames jobs run), `metrics` and
  // `batch_calls` (the cap SelectFrames shares with Propagate) are not
  // owned and must outlive the service.
  LabellingService(store::Store* store, JobService jobs, ServerMetrics* metrics,
                   CallLimit* batch_calls)
      : store_(store),
        jobs_(jobs),
        metrics_(metrics),
        batch_calls_(batch_calls) {}

  grpc::ServerReadReactor<v1::Frame>* UploadSequence(
      grpc::CallbackServerContext* context,
      v1::UploadSummary* summary) override;
  grpc::ServerUnaryReactor* ListSequences(
      grpc::CallbackServerContext* context,
      const v1::ListSequencesRequest* request,
      v1::ListSequencesResponse* response) override;
  grpc::ServerUnaryReactor* GetSequence(grpc::CallbackServerContext* context,
                                        const v1::GetSequenceRequest* request,
                                        v1::SequenceInfo* response) override;
  grpc::ServerReadReactor<v1::Mask>* SubmitMasks(
      grpc::CallbackServerContext* context, v1::MaskReceipt* receipt) override;
  grpc::ServerWriteReactor<v1::Frame>* GetFrames(
      grpc::CallbackServerContext* context,
      const v1::GetFramesRequest* request) override;
  grpc::ServerWriteReactor<v1::Pick>* SelectFrames(
      grpc::CallbackServerContext* context,
      const v1::SelectRequest* request) override;
  grpc::ServerUnaryReactor* GetAnnotationStatus(
      grpc::CallbackServerContext* context,
      const v1::AnnotationStatusRequest* request,
      v1::AnnotationStatus* response) override;

 private:
  // GetAnnotationStatus's answer. Errors: NOT_FOUND for an unknown sequence.
  absl::Status AnnotationStatusOf(const std::string& sequence_id,
                                  v1::AnnotationStatus* out) const;

  store::Store* const store_;
  const JobService jobs_;
  ServerMetrics* const metrics_;
  CallLimit* const batch_calls_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_LABELLING_SERVICE_H_
