// File: core/selection/students.h
//
// Students that give eq. 3 its uncertainty E(i), and selection in rounds
// (design.md §1.2; Hoyer et al.'s label_selection_main). A student is
// retrained on R_A at each round and scores every frame of the pool:
//   DepthStudent         ridge regression (closed form) from frozen patch
//                        features to the teacher SDE's pseudo-depth at patch
//                        resolution; E = mean |log(1+d_s) - log(1+d_t)|.
//   LabelEntropyStudent  entropy or margin of a propagated label
//                        distribution, for rounds where R_A has masks; the
//                        propagation (core/propagation) is plugged in as a
//                        function from keyframes to per-frame probabilities.
#ifndef TRANSEG_CORE_SELECTION_STUDENTS_H_
#define TRANSEG_CORE_SELECTION_STUDENTS_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/features/feature_extractor.h"
#include "core/nn/matrix.h"
#include "core/selection/fps.h"
#include "opencv2/core.hpp"

namespace transeg::selection {

class Student {
 public:
  virtual ~Student() = default;
  // Retrains on the frames of `labelled` (R_A, pool rows) and returns E(i)
  // for every frame of the pool (labelled ones included; FPS never picks
  // them again). Errors: INVALID_ARGUMENT for a row outside the pool or no
  // labelled frame; those of the underlying model.
  virtual absl::StatusOr<std::vector<float>> TrainAndScore(
      absl::Span<const int> labelled) = 0;
};

struct DepthStudentOptions {
  // Ridge penalty alpha on the weights (not the bias), relative to the
  // number of training patches: (X^T X + alpha * rows * I) w = X^T y.
  double ridge = 1e-2;
  // Threads for scoring the pool (frames split over them).
  int num_threads = 1;
};

// Hoyer's pseudo-depth target at patch resolution: the teacher disparity
// area-averaged to grid_h x grid_w, min-max normalised to [0, 1] per frame
// (his 8-bit PNG targets, without the quantisation). Row y * grid_w + x.
// Errors: INVALID_ARGUMENT for an empty or non-CV_32FC1 disparity.
absl::StatusOr<nn::Vector> PseudoDepthTarget(const cv::Mat& disparity,
                                             int grid_h, int grid_w);

class DepthStudent : public Student {
 public:
  // `features[i]` are frozen patch features of pool frame i; `targets[i]`
  // its PseudoDepthTarget on the same grid (features[i].patches.rows()
  // values). Keeps both: memory is the pool's patch features.
  // Errors: INVALID_ARGUMENT for sizes that differ (frame named), an empty
  // pool, non-finite values or a negative ridge.
  static absl::StatusOr<std::unique_ptr<DepthStudent>> Create(
      std::vector<features::FeatureMap> features,
      std::vector<nn::Vector> targets, const DepthStudentOptions& options);

  // Solves the ridge regression on R_A's patches, then
  // E(i) = mean over patches |log(1 + clamp(d_s, 0, 1)) - log(1 + d_t)|
  // (Hoyer's "abs_log"; his Cityscapes sky and ego-car masks are not used).
  absl::StatusOr<std::vector<float>> TrainAndScore(
      absl::Span<const int> labelled) override;

 private:
  DepthStudent(std::vector<features::FeatureMap> features,
               std::vector<nn::Vector> targets, DepthStudentOptions options)
      : features_(std::move(features)),
        targets_(std::move(targets)),
        options_(options) {}

  std::vector<features::FeatureMap> features_;
  std::vector<nn::Vector> targets_;
  DepthStudentOptions options_;
};

enum class LabelUncertaintyMeasure {
  // Mean over positions of -sum_c p_c log p_c.
  kEntropy,
  // Mean over positions of 1 - (p_top1 - p_top2).
  kMargin,
};

// Uncertainty of one frame's propagated labels: `probabilities` is
// [positions, classes] (LabelPropagator's soft rows); each row is
// normalised to sum 1 first; rows summing to 0 (void) are left out.
// Errors: INVALID_ARGUMENT for no classes, negative or non-finite values,
// or no non-void row.
absl::StatusOr<double> LabelUncertainty(const nn::RowMatrix& probabilities,
                                        LabelUncertaintyMeasure measure);

// Propagates the masks of `keyframes` (pool rows) to every pool frame and
// returns one [positions, classes] probability map per frame.
using PropagateLabelsFn =
    std::function<absl::StatusOr<std::vector<nn::RowMatrix>>(
        absl::Span<const int> keyframes)>;

class LabelEntropyStudent : public Student {
 public:
  LabelEntropyStudent(PropagateLabelsFn propagate,
                      LabelUncertaintyMeasure measure)
      : propagate_(std::move(propagate)), measure_(measure) {}
  // "Training" is propagating from R_A; E(i) = LabelUncertainty of frame i.
  // Errors: those of the propagation and of LabelUncertainty (frame named).
  absl::StatusOr<std::vector<float>> TrainAndScore(
      absl::Span<const int> labelled) override;

 private:
  PropagateLabelsFn propagate_;
  LabelUncertaintyMeasure measure_;
};

struct RoundsOptions {
  // Size of R_A after each round, strictly increasing (Hoyer on CamVid:
  // 25, 50, 100). Round 0 is pure diversity (eq. 2); each later round
  // retrains the student on R_A and runs eq. 3.
  std::vector<int> schedule = {25, 50, 100};
  // lambda_E of eq. 3 (Hoyer: 1000 with 8192-d standardised descriptors).
  double lambda = 1000.0;
  // Row of the first pick.
  int first = 0;
  // Threads for the min-distance updates.
  int num_threads = 1;
};

struct RoundsResult {
  // R_A in pick order; uncertainty/score are those of the round the frame
  // was picked in.
  std::vector<Pick> picks;
  // E(i) of every pool frame, per round after round 0.
  std::vector<std::vector<float>> uncertainty;
};

// Selection in rounds. `student` may be null: then every round is pure
// diversity (and equals one FPS to the last budget).
// Errors: INVALID_ARGUMENT for an empty or non-increasing schedule; those
// of FarthestPointSampling and of the student (round named).
absl::StatusOr<RoundsResult> SelectInRounds(const nn::RowMatrix& descriptors,
                                            Student* student,
                                            const RoundsOptions& options);

}  // namespace transeg::selection

#endif  // TRANSEG_CORE_SELECTION_STUDENTS_H_
