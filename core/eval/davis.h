// File: core/eval/davis.h
//
// DAVIS video-object-segmentation measures, as the official
// davis2017-evaluation code computes them (metrics.py, utils.py,
// evaluation.py): region similarity J, boundary measure F, their per-object
// statistics (mean, recall, decay) and the semi-supervised protocol.
// Masks are CV_8UC1, non-zero = inside. All functions are pure and
// thread-safe.
#ifndef TRANSEG_CORE_EVAL_DAVIS_H_
#define TRANSEG_CORE_EVAL_DAVIS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace transeg::eval {

// Region similarity J = |S ∩ G \ V| / |S ∪ G \ V| (db_eval_iou); 1 when the
// union is empty. `void_mask` may be empty (no void pixels).
// REQUIRES: all masks CV_8UC1 of one size.
double RegionSimilarity(const cv::Mat& gt, const cv::Mat& pred,
                        const cv::Mat& void_mask = cv::Mat());

// One-pixel boundary map of a binary mask (seg2bmap, D. Martin, BSDS 2003):
// b = seg^E(seg) | seg^S(seg) | seg^SE(seg), with the last row compared to
// its east neighbour only, the last column to its south neighbour only and
// the bottom-right pixel 0. Returns CV_8UC1 {0,1}. REQUIRES: CV_8UC1.
cv::Mat BoundaryMap(const cv::Mat& mask);

// Boundary tolerance in pixels: ceil(0.008 * sqrt(H^2 + W^2)), as f_measure
// with bound_th = 0.008 (8 px at 854x480, 19 px at 1920x1200).
int BoundaryTolerance(cv::Size size);

// Boundary measure F (db_eval_boundary / f_measure): boundary maps of both
// masks (void pixels removed first), each dilated by a disk of radius
// BoundaryTolerance; precision = matched predicted boundary / predicted
// boundary, recall = matched GT boundary / GT boundary, F = 2PR/(P+R) (0 when
// P+R = 0). Empty cases as the official code: both boundaries empty P=R=1;
// only the prediction empty P=1,R=0; only the GT empty P=0,R=1.
// REQUIRES: all masks CV_8UC1 of one size.
double BoundaryMeasure(const cv::Mat& gt, const cv::Mat& pred,
                       const cv::Mat& void_mask = cv::Mat());

// Per-object statistics over per-frame values x_1..x_N (db_statistics).
struct Statistics {
  // Mean of x.
  double mean = 0;
  // Fraction of frames with x > 0.5.
  double recall = 0;
  // mean(first quarter) - mean(last quarter), quarters cut at
  // round(linspace(1, N, 5)) - 1 and sharing their edge frames. Computed with
  // int indices: the official uint8 cast overflows past 256 frames.
  double decay = 0;
};
// REQUIRES: !values.empty().
Statistics ComputeStatistics(const std::vector<double>& values);

// One object of one sequence.
struct ObjectResult {
  // "<sequence>_<object id>", as the official per-sequence CSV names it.
  std::string name;
  // Per evaluated frame (first and last frame excluded).
  std::vector<double> j;
  std::vector<double> f;
  Statistics j_stats;
  Statistics f_stats;
};

// Scores one sequence under the semi-supervised protocol, one frame at a
// time (memory does not grow with the sequence): the object count is the
// largest id in the first GT frame (255 is void and read as 0), only frames
// 1..N-2 are scored (the first and last are dropped, so the caller feeds
// exactly those), no void mask is applied, and each object k
// compares GT == k with prediction == k. Predictions of another size are
// resized to the GT with nearest neighbour. Not thread-safe; use one per
// sequence.
class SemiSupervisedSequence {
 public:
  // `first_gt` is the sequence's first GT frame (CV_8UC1 ids).
  // Errors: INVALID_ARGUMENT when it is not CV_8UC1 or holds no object.
  static absl::StatusOr<SemiSupervisedSequence> Create(std::string sequence,
                                                       const cv::Mat& first_gt);

  // Scores the next evaluated frame (frames 1..N-2 of an N-frame sequence).
  // Errors: INVALID_ARGUMENT when a map is not CV_8UC1 or empty, or the
  // prediction holds an id above the object count (the official code exits).
  absl::Status AddFrame(const cv::Mat& gt, const cv::Mat& pred);

  // Returns one result per object over the frames added.
  // Errors: FAILED_PRECONDITION when no frame was added (a sequence needs
  // three frames to have one evaluated frame).
  absl::StatusOr<std::vector<ObjectResult>> Finish() const;

  int num_objects() const { return num_objects_; }

 private:
  SemiSupervisedSequence(std::string sequence, int num_objects);

  std::string sequence_;
  int num_objects_;
  // [object][evaluated frame].
  std::vector<std::vector<double>> j_;
  std::vector<std::vector<double>> f_;
};

// Global DAVIS figures, means over all objects of all sequences.
struct DavisSummary {
  Statistics j;  // J-Mean, J-Recall, J-Decay
  Statistics f;  // F-Mean, F-Recall, F-Decay
  // (J-Mean + F-Mean) / 2.
  double j_and_f = 0;
};
// REQUIRES: !objects.empty().
DavisSummary Summarise(const std::vector<ObjectResult>& objects);

}  // namespace transeg::eval

#endif  // TRANSEG_CORE_EVAL_DAVIS_H_
