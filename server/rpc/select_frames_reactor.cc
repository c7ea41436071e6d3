// File: server/rpc/select_frames_reactor.cc
#include "server/rpc/select_frames_reactor.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "proto/grpc_status.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

SelectFramesReactor::SelectFramesReactor(
    CallLimit::Slot slot, store::Store* store,
    std::shared_ptr<const ServedModels> models, ServerMetrics* metrics,
    grpc::CallbackServerContext* context, const v1::SelectRequest& request)
    : slot_(std::move(slot)),
      store_(store),
      models_(std::move(models)),
      metrics_(metrics),
      context_(context),
      request_(request) {
  // Started last: the worker reads every member above.
  worker_ = std::thread([this] { Run(); });
}

bool SelectFramesReactor::Cancelled() const {
  return cancelled_.load() || context_->IsCancelled();
}

void SelectFramesReactor::OnCancel() { cancelled_.store(true); }

void SelectFramesReactor::OnWriteDone(bool ok) {
  absl::MutexLock lock(&mu_);
  write_done_ = true;
  write_ok_ = ok;
}

void SelectFramesReactor::OnDone() {
  // The worker's last act was Finish, so this join is short. gRPC runs
  // OnDone on its own threads, but guard against being called on the
  // worker's.
  if (worker_.get_id() == std::this_thread::get_id()) {
    worker_.detach();
  } else {
    worker_.join();
  }
  delete this;
}

void SelectFramesReactor::Run() {
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<FrameSelection> selection = SelectFramesFromStore(
      *store_, *models_, request_, [this] { return Cancelled(); });
  absl::Status status = selection.status();
  if (status.ok()) {
    // Durable before the first pick is acknowledged to the client.
    const std::vector<std::string> sequences(request_.sequence_ids().begin(),
                                             request_.sequence_ids().end());
    status = store_->PutPicks(request_.round(), sequences, selection->picks);
  }
  if (status.ok()) {
    metrics_->ObserveSelection(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count(),
        static_cast<int64_t>(selection->picks.size()));
    status = Stream(*selection);
  }
  slot_.Reset();  // The work is over: the client may start the next call.
  // A call the client gave up on ends CANCELLED whatever the worker was at.
  Finish(Cancelled() ? grpc::Status::CANCELLED : ToGrpcStatus(status));
}

absl::Status SelectFramesReactor::Stream(const FrameSelection& selection) {
  for (size_t k = 0; k < selection.picks.size(); ++k) {
    if (Cancelled()) return absl::CancelledError("cancelled by the client");
    const store::PickRecord& p = selection.picks[k];
    pick_.Clear();
    pick_.set_sequence_id(p.sequence_id);
    pick_.set_index(p.index);
    pick_.set_rank(p.rank);
    pick_.set_diversity(p.diversity);
    pick_.set_uncertainty(p.uncertainty);
    pick_.set_score(p.score);
    pick_.mutable_batch()->set_begin(p.batch.begin);
    pick_.mutable_batch()->set_end(p.batch.end);
    ToProto(selection.frames[k], pick_.mutable_frame());
    if (request_.include_images()) {
      absl::StatusOr<std::string> bytes =
          store_->ReadFrame(p.sequence_id, p.index);
      if (!bytes.ok()) return bytes.status();
      pick_.mutable_frame()->set_image(std::move(*bytes));
    }
    {
      absl::MutexLock lock(&mu_);
      write_done_ = false;
    }
    StartWrite(&pick_);
    // Every write completes, with ok = false when the call is cancelled.
    absl::MutexLock lock(&mu_);
    mu_.Await(absl::Condition(&write_done_));
    if (!write_ok_) return absl::CancelledError("the client went away");
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
