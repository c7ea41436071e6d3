// File: server/jobs/stored_scoring.h
//
// What Score computes. Label pairs (a prediction and its ground truth, class
// ids) are scored either as one confusion matrix over all pairs (mIoU, as
// eval::ScoreSegmentation scores folders: predictions resized to the ground
// truth with nearest neighbour) or as one sequence with the DAVIS
// semi-supervised protocol (J&F, as eval::ScoreVideoObjects scores a folder:
// objects from the first ground truth, pairs 1..N-2 evaluated). A stored
// sequence is scored as the pairs of its frames holding both a prediction
// and ground truth. Plain functions over core types: the Score RPC
// (server/rpc/segmentation_service.h) translates the wire's pairs and
// report. docs/scoring.md.
#ifndef TRANSEG_SERVER_JOBS_STORED_SCORING_H_
#define TRANSEG_SERVER_JOBS_STORED_SCORING_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/eval/davis.h"
#include "core/store/store.h"
#include "opencv2/core.hpp"

namespace transeg::server {

enum class ScoreMetric { kMiou, kJf };

struct ScoreOptions {
  ScoreMetric metric = ScoreMetric::kMiou;
  // A built-in ontology's name (clients name ontologies; they never make
  // the server open a file). Default (empty): "davis" for kJf, "rellis" for
  // kMiou; for a stored sequence, the one its masks agree on.
  std::string ontology = "";
};

// The pairs of one call, decoded one at a time as they are scored, so that
// only one pair's maps are held at once.
class LabelPairs {
 public:
  enum class Side { kPrediction, kGroundTruth };

  virtual ~LabelPairs() = default;

  virtual int size() const = 0;
  // Pair `i`'s name ("00003"; a stored frame's index).
  virtual std::string Name(int i) const = 0;
  // One side of pair `i` as class ids (CV_8UC1), checked against
  // `ontology`. Errors: INVALID_ARGUMENT saying what does not decode or
  // check (the caller names the pair and side).
  virtual absl::StatusOr<cv::Mat> Decode(
      int i, Side side, const data::Ontology& ontology) const = 0;
};

struct ScoreResult {
  struct ClassRow {
    int id = 0;
    // The ontology's name of the class, "id_<id>" when it has none.
    std::string name;
    double iou = 0;
    int64_t gt_pixels = 0;
  };

  ScoreMetric metric = ScoreMetric::kMiou;
  // Pairs scored: all of them with kMiou, all but the first and the last
  // with kJf.
  int frames = 0;
  // kMiou: mean IoU and pixel accuracy of the one confusion matrix, and
  // the classes present in it, ascending.
  double miou = 0;
  double pixel_accuracy = 0;
  std::vector<ClassRow> per_class;
  // kJf: J, F and their mean.
  eval::DavisSummary davis;
};

// Scores `pairs` as described in the file comment.
// Errors: INVALID_ARGUMENT for no pairs, an unknown ontology name, fewer
// than 3 pairs with kJf, or a pair that does not decode or score (the
// message names it: pair 3 ("00003") prediction: ...).
absl::StatusOr<ScoreResult> ScorePairs(const LabelPairs& pairs,
                                       const ScoreOptions& options);

// Scores stored sequence `id`'s predictions against its ground truth over
// the frames holding both, in index order, as ScorePairs scores pairs
// named by their frames' indices. Without options.ontology every mask
// involved must name the same one.
// Errors: NOT_FOUND for an unknown sequence; FAILED_PRECONDITION when it
// has no predictions, no ground truth, no frame with both, or masks of
// different ontologies and none given; those of the store; those of
// ScorePairs.
absl::StatusOr<ScoreResult> ScoreStoredSequence(const store::Store& store,
                                                const std::string& id,
                                                const ScoreOptions& options);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_JOBS_STORED_SCORING_H_
