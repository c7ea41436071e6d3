// File: server/jobs/stored_propagation.h
//
// What a Propagate job over a stored sequence runs on: the stored frames
// as a propagation::FrameSource, and the keyframes' labels resolved from
// the stored annotations. Plain functions over the Store; the job
// (server/rpc/propagation_job.h) only translates and emits.
#ifndef TRANSEG_SERVER_JOBS_STORED_PROPAGATION_H_
#define TRANSEG_SERVER_JOBS_STORED_PROPAGATION_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/propagation/sequence_propagation.h"
#include "core/store/store.h"
#include "opencv2/core.hpp"

namespace transeg::server {

// The stored frames of one sequence, in the order of `records` (index
// order as Store::ListFrames gives them). Read decodes a frame; its errors
// name the frame ("frame <sequence>/<index>: ..."). `store` is not owned
// and must outlive this.
class StoredFrames final : public propagation::FrameSource {
 public:
  StoredFrames(const store::Store* store,
               std::vector<store::FrameRecord> records)
      : store_(store), records_(std::move(records)) {}

  int size() const override { return static_cast<int>(records_.size()); }
  absl::StatusOr<cv::Mat> Read(int t) const override;
  std::string Name(int t) const override;

  const store::FrameRecord& record(int t) const { return records_[t]; }

 private:
  const store::Store* const store_;
  const std::vector<store::FrameRecord> records_;
};

// The keyframes a run starts from and the one ontology their labels share.
struct StoredKeyframes {
  // Built-in; never null on success.
  const data::Ontology* ontology = nullptr;
  std::string ontology_name;
  // In keyframe order; positions index `records` of ResolveKeyframes.
  std::vector<propagation::KeyframeLabels> labels;
};

// Resolves the keyframes of sequence `id`, whose frames are `records`:
// `requested` (sorted and deduplicated here), or every annotated frame when
// it is empty; each must be a stored frame with an annotation mask, and all
// their annotations must name the same built-in ontology.
// Errors: FAILED_PRECONDITION when the sequence has no annotation masks, a
// keyframe has none, the annotations name different ontologies or an
// unknown one; OUT_OF_RANGE for a keyframe that is not a stored frame;
// those of reading and decoding a mask (naming it).
absl::StatusOr<StoredKeyframes> ResolveKeyframes(
    const store::Store& store, const std::string& id,
    const std::vector<store::FrameRecord>& records,
    std::vector<int64_t> requested);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_JOBS_STORED_PROPAGATION_H_
