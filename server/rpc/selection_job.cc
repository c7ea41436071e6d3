// File: server/rpc/selection_job.cc
#include "server/rpc/selection_job.h"

#include <chrono>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "server/jobs/frame_selection.h"
#include "server/rpc/proto_convert.h"
#include "transeg/v1/labelling.pb.h"

namespace transeg::server {

absl::Status RunSelectionJob(store::Store& store, const ServedModels& models,
                             ServerMetrics& metrics, JobContext& context) {
  v1::SelectRequest wire;
  if (!wire.ParseFromString(context.job().request)) {
    return absl::InvalidArgumentError(
        absl::StrCat("job ", context.job().id, ": the request does not parse"));
  }
  const auto start = std::chrono::steady_clock::now();
  TRANSEG_ASSIGN_OR_RETURN(const SelectionRequest request,
                           ToSelectionRequest(wire));
  TRANSEG_ASSIGN_OR_RETURN(
      const FrameSelection selection,
      SelectFramesFromStore(store, models, request,
                            [&context] { return context.stopped(); }));
  // A job stopped while it selected stores nothing.
  if (context.stopped()) return context.stop_status();
  // Durable before the first pick is recorded, so before any follower
  // hears of it.
  TRANSEG_RETURN_IF_ERROR(
      store.PutPicks(request.round, request.sequence_ids, selection.picks));
  metrics.ObserveSelection(SecondsSince(start),
                           static_cast<int64_t>(selection.picks.size()));
  for (size_t k = 0; k < selection.picks.size(); ++k) {
    const store::PickRecord& p = selection.picks[k];
    v1::Pick pick;
    pick.set_sequence_id(p.sequence_id);
    pick.set_index(p.index);
    pick.set_rank(p.rank);
    pick.set_diversity(p.diversity);
    pick.set_uncertainty(p.uncertainty);
    pick.set_score(p.score);
    pick.mutable_batch()->set_begin(p.batch.begin);
    pick.mutable_batch()->set_end(p.batch.end);
    ToProto(selection.frames[k], pick.mutable_frame());
    pick.set_job_id(context.job().id);
    TRANSEG_RETURN_IF_ERROR(context.Emit(pick.SerializeAsString()));
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
