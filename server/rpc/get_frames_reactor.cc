// File: server/rpc/get_frames_reactor.cc
#include "server/rpc/get_frames_reactor.h"

#include <algorithm>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

GetFramesReactor::GetFramesReactor(store::Store* store,
                                   grpc::CallbackServerContext* context,
                                   const v1::GetFramesRequest& request)
    : StoredStreamReactor(context),
      store_(store),
      metadata_only_(request.metadata_only()) {
  Start(Resolve(request));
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

absl::Status GetFramesReactor::Fill(const store::FrameRecord& record,
                                    size_t /*position*/, size_t /*total*/,
                                    v1::Frame* out) {
  ToProto(record, out);
  if (!metadata_only_) {
    TRANSEG_ASSIGN_OR_RETURN(
        std::string bytes, store_->ReadFrame(record.sequence_id, record.index));
    out->set_image(std::move(bytes));
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
