#include "server/rpc/get_frames_reactor.h"

#include <algorithm>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "proto/grpc_status.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

GetFramesReactor::GetFramesReactor(store::Store* store,
                                   grpc::CallbackServerContext* context,
                                   const v1::GetFramesRequest& request)
    : store_(store),
      context_(context),
      metadata_only_(request.metadata_only()) {
  absl::StatusOr<std::vector<store::FrameRecord>> records = Resolve(request);
  if (!records.ok()) {
    Finish(ToGrpcStatus(records.status()));
    return;
  }
  records_ = std::move(*records);
  WriteNext();
}

absl::StatusOr<std::vector<store::FrameRecord>> GetFramesReactor::Resolve(
    const v1::GetFramesRequest& request) {
  int64_t begin = 0;
  int64_t end = std::numeric_limits<int64_t>::max();
  if (request.indices_size() == 0 && request.has_range()) {
    begin = request.range().begin();
    end = request.range().end();
    if (begin < 0 || end < begin) {
      return absl::InvalidArgumentError(absl::StrCat(
          "range [", begin, ", ", end, ") is not a valid index range"));
    }
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<store::FrameRecord> stored,
      store_->ListFrames(request.sequence_id(), begin, end));
  if (request.indices_size() == 0) return stored;
  std::map<int64_t, const store::FrameRecord*> by_index;
  for (const store::FrameRecord& r : stored) by_index[r.index] = &r;
  std::vector<int64_t> wanted(request.indices().begin(),
                              request.indices().end());
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  std::vector<store::FrameRecord> selected;
  for (int64_t index : wanted) {
    auto it = by_index.find(index);
    if (it == by_index.end()) {
      return absl::OutOfRangeError(absl::StrCat("frame ", request.sequence_id(),
                                                "/", index, " is not stored"));
    }
    selected.push_back(*it->second);
  }
  return selected;
}

void GetFramesReactor::WriteNext() {
  if (context_->IsCancelled()) {
    Finish(grpc::Status::CANCELLED);
    return;
  }
  if (next_ == records_.size()) {
    Finish(grpc::Status::OK);
    return;
  }
  const store::FrameRecord& record = records_[next_++];
  frame_.Clear();
  ToProto(record, &frame_);
  if (!metadata_only_) {
    absl::StatusOr<std::string> bytes =
        store_->ReadFrame(record.sequence_id, record.index);
    if (!bytes.ok()) {
      Finish(ToGrpcStatus(bytes.status()));
      return;
    }
    frame_.set_image(std::move(*bytes));
  }
  StartWrite(&frame_);
}

void GetFramesReactor::OnWriteDone(bool ok) {
  if (!ok) {  // The client went away.
    Finish(grpc::Status::CANCELLED);
    return;
  }
  WriteNext();
}

}  // namespace transeg::server
