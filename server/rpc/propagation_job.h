// File: server/rpc/propagation_job.h
//
// The job behind a Propagate call (docs/jobs.md), run by a JobRunner on
// whichever replica claims it. It resolves the serialized
// v1::PropagateRequest against the store (server/jobs/stored_propagation.h)
// and runs core/propagation's PropagateSequence over the stored frames from
// their annotation masks. Each frame's label map is stored as the frame's
// prediction mask (durable) before its FrameSegmentation is recorded as the
// job's next event, which is what every call following the job streams.
//
// The job stops between frames when it is cancelled, taken over, or its
// replica shuts down (JobContext::stopped()); the predictions it stored
// stay. Concurrent jobs on one sequence each replace its predictions frame
// by frame; the latest write of a frame wins.
#ifndef TRANSEG_SERVER_RPC_PROPAGATION_JOB_H_
#define TRANSEG_SERVER_RPC_PROPAGATION_JOB_H_

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/jobs/job_runner.h"
#include "server/models/model_directory.h"
#include "server/ops/telemetry.h"

namespace transeg::server {

// JobRecord::kind of Propagate jobs.
inline constexpr char kPropagateJobKind[] = "propagate";

// Runs the Propagate job of `context` over `store` with the models of
// `models` (the snapshot current when the job started), recording metrics
// in `metrics`. Errors: those Propagate documents (proto/transeg/v1/
// segmentation.proto): NOT_FOUND for an unknown sequence or model,
// FAILED_PRECONDITION for missing annotations, OUT_OF_RANGE for a keyframe
// that is not stored, INVALID_ARGUMENT for a bad parameter or a request
// that does not parse; the stop status when the job was stopped.
absl::Status RunPropagationJob(store::Store& store, const ServedModels& models,
                               ServerMetrics& metrics, JobContext& context);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_PROPAGATION_JOB_H_
