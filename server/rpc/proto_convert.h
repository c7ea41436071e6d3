// File: server/rpc/proto_convert.h
//
// Translation between wire messages (transeg.v1) and core types. Services
// call these and nothing else touches both worlds.
#ifndef TRANSEG_SERVER_RPC_PROTO_CONVERT_H_
#define TRANSEG_SERVER_RPC_PROTO_CONVERT_H_

#include <string>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/store/store.h"
#include "opencv2/core.hpp"
#include "server/jobs/frame_selection.h"
#include "server/jobs/stored_scoring.h"
#include "transeg/v1/common.pb.h"
#include "transeg/v1/labelling.pb.h"
#include "transeg/v1/segmentation.pb.h"

namespace transeg::server {

// Moves the image bytes out of `frame` (it is left without them). Its
// intrinsics are copied when present (unchecked: the store validates them).
store::FrameUpload ToFrameUpload(v1::Frame* frame);

void ToProto(const store::SequenceInfo& info, v1::SequenceInfo* out);

// Fills every field but the image bytes.
void ToProto(const store::FrameRecord& record, v1::Frame* out);

// The largest label map accepted over the wire, in pixels (2^27, e.g.
// 16384 x 8192): bounds what a few RLE runs can make the server allocate.
inline constexpr int64_t kMaxLabelMapPixels = int64_t{1} << 27;

// Decodes a wire label map to ids (CV_8UC1) and checks it. A PNG is read as
// data::DecodeLabelMap reads label files (grey ids, palette indices, DAVIS
// {0,255} masks as object 1); RLE ids are taken as they are. Checks: width
// and height positive with at most kMaxLabelMapPixels pixels, and equal to
// the decoded PNG's size; RLE ids and lengths of one count, ids 0-255, runs
// summing to width * height; every id a class of `ontology`.
// Errors: INVALID_ARGUMENT saying which check failed.
absl::StatusOr<cv::Mat> ToLabelIds(const v1::LabelMap& labels,
                                   const data::Ontology& ontology);

// The request in core types, its fields unchecked (SelectFramesFromStore
// checks them); UNSPECIFIED enum values are the defaults they stand for.
// Errors: INVALID_ARGUMENT for an enum value labelling.proto does not
// define ("unknown strategy 7", "unknown student 9", "unknown
// descriptor_source 5").
absl::StatusOr<SelectionRequest> ToSelectionRequest(
    const v1::SelectRequest& request);

// The request's metric and ontology (METRIC_UNSPECIFIED is mIoU).
// Errors: INVALID_ARGUMENT "unknown metric <n>".
absl::StatusOr<ScoreOptions> ToScoreOptions(const v1::ScoreRequest& request);

// The pairs of a pairs-form ScoreRequest, each side decoded by ToLabelIds
// when it is scored. `pairs` must outlive this.
class WireLabelPairs final : public LabelPairs {
 public:
  explicit WireLabelPairs(const v1::LabelPairs& pairs) : pairs_(pairs) {}

  int size() const override { return pairs_.pairs_size(); }
  std::string Name(int i) const override { return pairs_.pairs(i).name(); }
  absl::StatusOr<cv::Mat> Decode(int i, Side side,
                                 const data::Ontology& ontology) const override;

 private:
  const v1::LabelPairs& pairs_;
};

// Sets the fields of `result.metric` (miou, pixel_accuracy, per_class; or
// j, f, j_and_f) and frames.
void ToProto(const ScoreResult& result, v1::ScoreReport* out);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_PROTO_CONVERT_H_
