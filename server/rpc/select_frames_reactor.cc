// File: server/rpc/select_frames_reactor.cc
#include "server/rpc/select_frames_reactor.h"

#include <string>
#include <utility>
#include <vector>

#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "server/jobs/frame_selection.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

SelectFramesReactor::SelectFramesReactor(
    CallLimit::Slot slot, store::Store* store,
    std::shared_ptr<const ServedModels> models, ServerMetrics* metrics,
    const v1::SelectRequest& request)
    : WorkerStreamReactor(std::move(slot), {.capacity = 1}),
      store_(store),
      models_(std::move(models)),
      metrics_(metrics),
      request_(request) {
  StartWorker();  // Last: the worker reads every member above.
}

absl::Status SelectFramesReactor::Produce() {
  const auto start = std::chrono::steady_clock::now();
  TRANSEG_ASSIGN_OR_RETURN(const SelectionRequest request,
                           ToSelectionRequest(request_));
  TRANSEG_ASSIGN_OR_RETURN(
      const FrameSelection selection,
      SelectFramesFromStore(*store_, *models_, request,
                            [this] { return cancelled(); }));
  // Durable before the first pick is acknowledged to the client.
  TRANSEG_RETURN_IF_ERROR(
      store_->PutPicks(request.round, request.sequence_ids, selection.picks));
  metrics_->ObserveSelection(SecondsSince(start),
                             static_cast<int64_t>(selection.picks.size()));
  for (size_t k = 0; k < selection.picks.size(); ++k) {
    // The previous pick is written: read this one's bytes only now.
    TRANSEG_RETURN_IF_ERROR(WaitForRoom());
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
    if (request_.include_images()) {
      TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                               store_->ReadFrame(p.sequence_id, p.index));
      pick.mutable_frame()->set_image(std::move(bytes));
    }
    TRANSEG_RETURN_IF_ERROR(Send(std::move(pick)));
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
