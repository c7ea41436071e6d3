// File: server/rpc/selection_job.h
//
// The job behind a SelectFrames call (docs/jobs.md), run by a JobRunner on
// whichever replica claims it. It runs the selection of the serialized
// v1::SelectRequest (server/jobs/frame_selection.h: decoding, descriptors,
// students, sampling), stores the round's picks durably (Store::PutPicks)
// and only then records each Pick, in pick order, as the job's next event.
// The events carry the frames' metadata, never their bytes: a call asking
// include_images reads them from the store as it streams.
//
// A job stopped (cancelled, taken over, its replica shutting down) while it
// selects stores nothing.
#ifndef TRANSEG_SERVER_RPC_SELECTION_JOB_H_
#define TRANSEG_SERVER_RPC_SELECTION_JOB_H_

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/jobs/job_runner.h"
#include "server/models/model_directory.h"
#include "server/ops/telemetry.h"

namespace transeg::server {

// JobRecord::kind of SelectFrames jobs.
inline constexpr char kSelectJobKind[] = "select";

// Runs the SelectFrames job of `context` over `store` with the models of
// `models` (the snapshot current when the job started), recording metrics
// in `metrics`. Errors: those SelectFrames documents (proto/transeg/v1/
// labelling.proto); INVALID_ARGUMENT for a request that does not parse;
// the stop status when the job was stopped.
absl::Status RunSelectionJob(store::Store& store, const ServedModels& models,
                             ServerMetrics& metrics, JobContext& context);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SELECTION_JOB_H_
