// File: core/propagation/flow_guided_pass.h
//
// The weight-free "flow" propagation method (issue 19): DINO's affinity vote
// (propagation_kernel.h, unchanged) fused with the previous frame's labels
// warped by dense optical flow, and refined to the image's edges, on a fine
// grid of `stride` pixels of the feature image (4 px: 2x the patch grid of
// ViT-S/8 and the builtin extractor, 4x that of /16).
//
// One pass = one keyframe propagated frame by frame in one direction. For
// frame t with its fine grey image g_t and DINO's vote v_t on the patch grid:
//
//   0. track   (track_keyframe, off by default) the flows composed into a
//              map from frame t's cells to the keyframe's; DINO's vote v_t
//              is computed with the keyframe's context entry warped along
//              it (Track), so that its window follows the motion;
//   0b. motion (motion_weight, 0.1) DINO's vote v_t compares features with
//              two channels appended: each patch's flow (step 1) against
//              the frame's median, standardised (WithMotionChannels);
//   1. flow    u = DIS(g_t -> g_{t-1}) (OpenCV's DISOpticalFlow, Kroeger et
//              al. ECCV 2016, PRESET_MEDIUM's patch search down to its
//              input itself, flow_finest_scale 0, without its variational
//              refinement, flow_refinement_iterations 0):
//              g_t(x) ~ g_{t-1}(x + u(x)), on the grey frames at
//              flow_scale (3) times the fine grid's resolution, then
//              area-averaged to the fine grid (in cells);
//              from zero, or from the last frame's flow (warm_start_flow,
//              off);
//   2. prior   W(x) = S_{t-1}(x + u(x)) (bilinear, borders replicated): the
//              labels move with the pixels, as in classical flow propagation
//              (OFL, Tsai et al. CVPR 2016, without its graph);
//   2b.        (consistency_sigma > 0, off) the flow weight a(x) lowered
//              where u and the backward flow disagree (occlusions);
//   3. vote    V = v_t upsampled bilinearly (align_corners = false) to the
//              fine grid;
//   4. fuse    F = (1 - a) V + a W, a = flow_weight: the vote re-anchors to
//              the keyframe and the FIFO (it fixes occlusions and flow drift),
//              the prior keeps boundaries where the patches are too coarse;
//   4b.        (confidence_fusion, off) a(x) shifted towards the more
//              decided of V and W at x;
//   5. refine  S_t = guided filter of each channel of F with g_t as guide
//              (He, Sun and Tang, ECCV 2010 / TPAMI 2013): labels follow the
//              image's edges at the fine resolution; clamped at 0 and rows
//              renormalised to sum 1. Off by default (guide_radius 0): on
//              DAVIS it cost J&F at stride 4 and gained 0.003 at stride 2
//              for 2x the time. (OpenCV's ximgproc guided filter comes with
//              libopencv-contrib-dev, 148 MB installed plus highgui, viz
//              and VTK; the filter is 20 lines of box filters here.)
//
// The fused map F (before refinement) goes on to frame t+1 as S_{t-1}'s
// successor; DINO's FIFO keeps DINO's own soft labels, untouched. Feeding
// F (area-averaged to the patch grid) back into the FIFO, or carrying the
// refined map forward, measured worse (DAVIS J&F 0.821 and 0.553 against
// 0.851, docs/benchmarks.md "Flow-guided propagation"): both blur the
// labels a little more every frame. Decoding is DINO's per-channel min-max
// normalisation, the normalised map upsampled bilinearly to the frame's
// size, then the argmax (DecodeFineLabels).
//
// Measured and left off (docs/benchmarks.md "Issue 19: propagation
// variants"; DAVIS blackswan / car-shadow / cows mean J&F at 1 keyframe /
// 5 uniform keyframes, defaults 0.851 / 0.934; RUGD creek mIoU 0.325 /
// 0.666): no variant moved the DAVIS 1-keyframe mean by more than +0.002
// (target 0.90). consistency_sigma 1-2 and confidence_fusion: DAVIS within
// +0.002, RUGD down 0.001-0.010; track_keyframe: DAVIS level (so DINO's
// window reach is not what holds car-shadow back), RUGD +0.007 / +0.001;
// flow_weight 0.6 / 0.7 / 0.8 (0.8 with consistency_sigma 0.5): DAVIS
// 5-keyframe mean +0.006 / +0.010 / +0.013 (car-shadow up, cows down) but
// synthetic seeds 1-3 down at 0.6 on all nine rows and RUGD at 5 keyframes
// down 0.004 at 0.7; the guided filter (radius 2-4)
// costs cows 0.02-0.10; warm_start_flow: DAVIS level, RUGD at 5 keyframes
// -0.016 (uniform) / +0.013 (DP keyframes).
//
// Memory: one fine map and one grey image per pass (at flow_scale times
// the fine grid: three quarters of the feature image's size each way by
// default), whatever the sequence length.
#ifndef TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_
#define TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_

#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/nn/matrix.h"
#include "core/propagation/propagation_kernel.h"
#include "opencv2/core.hpp"

namespace cv {
class DISOpticalFlow;
}  // namespace cv

namespace transeg::propagation {

// OpenCV's DIS presets (cv::DISOpticalFlow::PRESET_*): patch 8 / 8 / 12
// px, patch stride 4 / 4 / 3, 12 / 16 / 25 gradient descent iterations per
// patch, 0 / 5 / 5 variational refinement iterations per level. The finest
// scale is FlowGuidedOptions::flow_finest_scale's and the refinement
// iterations are FlowGuidedOptions::flow_refinement_iterations', whatever
// the preset.
enum class FlowPreset { kUltrafast = 0, kFast = 1, kMedium = 2 };

struct FlowGuidedOptions {
  // Pixels of the feature image per fine-grid cell.
  int stride = 4;
  // Weight a of the flow-warped previous labels in the fusion (0 = DINO's
  // vote upsampled and refined, 1 = flow warping alone after the keyframe).
  float flow_weight = 0.5f;
  // Guided filter window radius in fine cells (0 = no refinement, the
  // measured best at stride 4) and its regulariser eps on a grey guide in
  // [0, 1].
  int guide_radius = 0;
  float guide_eps = 1e-3f;
  // Occlusion handling (step 2b): the flow weight at cell x becomes
  // a * exp(-e(x)^2 / (2 s^2)), e(x) = |u(x) + u'(x + u(x))| the
  // forward-backward inconsistency in fine cells of u = DIS(g_t -> g_{t-1})
  // and u' = DIS(g_{t-1} -> g_t), s = consistency_sigma: where the flow
  // cannot be followed back (occlusion, disocclusion, a failed match) the
  // vote takes over. 0 = off (one flow per frame, a everywhere).
  float consistency_sigma = 0.0f;
  // Confidence-adaptive fusion (step 4b): the weight a(x) of step 2b becomes
  // a cW / (a cW + (1 - a) cV), cW and cV the largest share of the warped
  // and the voted row at x (a(x) where both are 0), so that the more decided
  // of the two maps leads. false = a(x) as is.
  bool confidence_fusion = false;
  // Keyframe tracking (step 0): the flows are composed into a track from
  // each frame's fine cells to the keyframe's, and the keyframe's entry of
  // DINO's context is, for this frame's vote only, the keyframe warped
  // along it: patch p gets the features and one-hot labels of the keyframe
  // patch under the track at p's centre (nearest). DINO's window (r
  // patches around the same position) then looks where the object went,
  // however far it moved since the keyframe. false = the keyframe as is
  // (DINO's context).
  bool track_keyframe = false;
  // DIS starts from the previous frame's flow of the same pass (OpenCV's
  // DIS takes an output of the right size as its initial flow) instead of
  // from zero. false = each frame's flow from zero.
  bool warm_start_flow = false;
  // Step 6 (the fused context, off by default): the frame's entry in
  // DINO's FIFO, which the next frames vote from, takes the fused labels
  // where they are decided: each patch whose mean of S_t over its fine
  // cells has a largest share >= fused_context_share gets that class
  // one-hot; the others keep DINO's own soft labels. Without it the FIFO
  // holds DINO's labels alone, and what the flow kept (a car's side as it
  // drives into a shadow and stops looking like the sunlit car) is voted
  // away again by the frames that lost it. One-hot, not S_t itself: feeding
  // the soft fused map back blurred the labels a little more every frame.
  // Measured (docs/benchmarks.md "Issue 19: lightness and the fused
  // context"): at 0.75, DAVIS car-shadow from 1 keyframe +0.027 J&F over
  // the default (+0.068 with lightness 1), but the synthetic seeds from 1
  // keyframe -0.04 to -0.09 mIoU (wrong flow made permanent), cows -0.008
  // and RUGD level; at 0.85 the synthetic loss is mostly gone and so is
  // the gain. 0 = off (DINO's FIFO as is); otherwise in (0, 1].
  float fused_context_share = 0.0f;
  // The coarsest pyramid level at which DIS stops refining the flow (its
  // finest scale; the level's flow is upsampled to DIS's input): 0 = the
  // input itself. PRESET_MEDIUM stops at 1, half the input's resolution.
  // Measured with the flow on the fine grid (flow_scale 1;
  // docs/benchmarks.md "Issue 19: the flow at the fine grid's
  // resolution"): 0 raised 18 of the 21 quality entries (RUGD creek and the
  // synthetic drives by up to 0.010) and lowered car-shadow from 1
  // keyframe by 0.005.
  int flow_finest_scale = 0;
  // Step 1's input resolution: DIS reads the grey frames at flow_scale
  // times the fine grid's size each way (FrameGuide), and its flow is
  // area-averaged down to the fine grid, where the labels are warped.
  // 1 = the fine grid itself (a quarter of the feature image at stride 4:
  // 214 x 120 at 480p, where PRESET_MEDIUM's 12-cell patches span 48 px
  // of the frame, so a moving object's flow bleeds into its background and
  // its labels lag behind it); 2 = half the feature image; 3 = three
  // quarters of it (642 x 360); 4 = the feature image itself. Measured
  // (docs/benchmarks.md "Issue 19: the flow at the feature image's
  // resolution"), against 1: 2 raised 16 of the 21 DAVIS, RUGD creek and
  // synthetic entries at 1 and 5 keyframes (DAVIS from 1 keyframe 0.889 ->
  // 0.895), for 1.2x the time a frame; 4 with MEDIUM's refinement reached
  // 0.900 from 1 keyframe at 2.1x the time forward (with two flows a
  // frame, bidirectional would pass the 0.25 s budget); 4 with ULTRAFAST
  // reached 0.900 at 1.3x but cost RUGD creek 0.025 at 5 keyframes. With
  // the refinement off (below), 3 costs 1.2x what 2 did with it.
  // In [1, 8].
  int flow_scale = 3;
  // DIS's preset (see FlowPreset).
  FlowPreset flow_preset = FlowPreset::kMedium;
  // DIS's variational refinement iterations on each pyramid level (its
  // setVariationalRefinementIterations; the presets' own are 0 / 5 / 5):
  // an energy minimisation that smooths the patch search's flow. It is
  // half of MEDIUM's time, and the patch search at a finer input buys more
  // (docs/benchmarks.md "Issue 19: the flow without DIS's refinement"):
  // on the feature image, 0 kept RUGD creek (0.689 at 5 keyframes) and
  // DAVIS from 1 keyframe (0.900) where a sparser patch stride lost RUGD
  // 0.022; on three quarters of it, 0 against the last default (half, 5
  // iterations) raised 15 of the 21 entries (DAVIS from 1 keyframe 0.895
  // -> 0.898, RUGD creek +0.002 to +0.005), kept 3 and lowered 3 by up to
  // 0.003, for 1.2x the time a frame (one flow 67 against 48 ms). >= 0.
  int flow_refinement_iterations = 0;
  // Step 0b, motion channels: the features DINO's vote compares are each
  // patch's appearance (its row L2-normalised) with two channels appended,
  // the patch's motion against the frame's, w (m(p) - med) / max(s, 1):
  // m(p) the mean of step 1's flow u over the patch's fine cells (in
  // cells), med its per-component median over the frame (the camera's
  // motion where the background covers most of the frame), s the root
  // mean square length of m - med over the frame, w = motion_weight. The
  // keyframe, which has no previous frame in its pass, takes the first
  // frame's motion. Patches that look alike but move apart (a car driving
  // into a shadow, against the shadowed road it passes) then stop voting
  // for each other; a car that moves with its own labels keeps them.
  // Standardised by s because a clip's motion sets its scale: the RUGD creek
  // frames (every 5th of the drive) and the synthetic drives move 3-11
  // cells rms, DAVIS 0.2-2; unscaled (w 0.1 per cell), RUGD lost up to
  // 0.020 and synthetic seed 1 0.084 from 1 keyframe. The floor of 1 cell
  // keeps a still frame's flow noise from being blown up to unit spread.
  // Measured (docs/benchmarks.md "Issue 19: motion channels"). 0 = off
  // (the extractor's features as they are).
  float motion_weight = 0.1f;
};

// Errors: INVALID_ARGUMENT naming the field for stride < 1, flow_weight
// outside [0, 1], guide_radius < 0, guide_eps <= 0, consistency_sigma
// < 0, fused_context_share outside [0, 1], flow_finest_scale < 0,
// motion_weight < 0, flow_scale outside [1, 8], a flow_preset that is
// none of FlowPreset's or flow_refinement_iterations < 0.
absl::Status ValidateFlowGuidedOptions(const FlowGuidedOptions& options);

// The fine grid of a feature image of grid_h x grid_w patches of
// `patch_size` pixels: ceil(grid * patch_size / stride) cells each way.
cv::Size FineGridSize(int grid_h, int grid_w, int patch_size, int stride);

// The guide of a frame for a pass whose fine grid is `fine`: its grey
// image (CV_32F in [0, 1]) area-resized from the feature image
// `resized_bgr` (8-bit BGR) to `flow_scale` times `fine` each way
// (FlowGuidedOptions::flow_scale). Preconditions: flow_scale >= 1.
cv::Mat FrameGuide(const cv::Mat& resized_bgr, cv::Size fine, int flow_scale);

// Step 2b's per-cell flow weight: a * exp(-e^2 / (2 sigma^2)), e(x) =
// |u(x) + u'(x + u(x))|, u = `flow` (frame t -> t-1) and u' = `back`
// (t-1 -> t), both CV_32FC2 of one size in cells, u' sampled bilinearly
// (borders replicated). Returns CV_32F. Preconditions: sigma > 0.
cv::Mat FlowConsistencyWeight(const cv::Mat& flow, const cv::Mat& back, float a,
                              float sigma);

// Step 4b: per cell, w cW / (w cW + (1 - w) cV), w = `weight` (CV_32F), cW
// and cV the largest of the `warped` and `voted` channels there (each
// CV_32F of weight's size, negative values read as 0); w where cW = cV = 0.
// Preconditions: voted.size() == warped.size() >= 1.
cv::Mat ConfidenceFusionWeight(const cv::Mat& weight,
                               const std::vector<cv::Mat>& voted,
                               const std::vector<cv::Mat>& warped);

// Step 6: the FIFO entry of a frame on the grid_h x grid_w patch grid of
// `patch_size` px, from its fine map `fine_soft` [fine.area(), C] (Step's
// S_t, on a fine grid of `stride` px) and DINO's soft labels `dino_soft`
// [grid_h * grid_w, C]: fine cell (x, y) belongs to patch
// (floor((x + 0.5) stride / patch_size), likewise y), clamped to the grid;
// a patch whose cells' mean has a largest share >= `share` gets that class
// one-hot (the first maximum), the others their row of dino_soft.
// Errors: INVALID_ARGUMENT when the shapes disagree or share is outside
// (0, 1].
absl::StatusOr<nn::RowMatrix> FusedContextLabels(const nn::RowMatrix& fine_soft,
                                                 cv::Size fine,
                                                 const nn::RowMatrix& dino_soft,
                                                 int grid_h, int grid_w,
                                                 int patch_size, int stride,
                                                 float share);

// Step 0b: `patches` [grid_h * grid_w, D] of a grid_h x grid_w patch grid
// of `patch_size` px, each row L2-normalised (a zero row stays zero), with
// the two motion channels of FlowGuidedOptions::motion_weight appended
// ([N, D + 2]): `flow` (CV_32FC2, in cells) is on the fine grid of
// `stride` px (FineGridSize), fine cell (x, y) belongs to patch
// (floor((x + 0.5) stride / patch_size), likewise y), clamped to the grid.
// Errors: INVALID_ARGUMENT when the shapes disagree or weight < 0.
absl::StatusOr<nn::RowMatrix> WithMotionChannels(const nn::RowMatrix& patches,
                                                 int grid_h, int grid_w,
                                                 int patch_size, int stride,
                                                 const cv::Mat& flow,
                                                 float weight);

class FlowGuidedPass {
 public:
  // `num_classes` channels (>= 1). Errors: those of
  // ValidateFlowGuidedOptions, INVALID_ARGUMENT for num_classes < 1.
  static absl::StatusOr<std::unique_ptr<FlowGuidedPass>> Create(
      const FlowGuidedOptions& options, int num_classes);
  ~FlowGuidedPass();

  // Starts a pass at a keyframe: its guide (FrameGuide: the fine grid is
  // its size divided by flow_scale) and its labels as one-hot rows on the
  // fine grid ([fine cells, C], OneHot of the mask PIL-nearest resized to
  // the fine grid).
  // Errors: INVALID_ARGUMENT when the guide's size is not a multiple of
  // flow_scale or the shapes disagree.
  absl::Status Start(const cv::Mat& guide, nn::RowMatrix onehot);

  // With track_keyframe (no-op otherwise): the keyframe's context entry
  // (LabelPropagator::keyframe_context(): its L2-normalised features and
  // one-hot labels on the grid_h x grid_w patch grid of `patch_size` px)
  // for Track. Call after Start. Errors: INVALID_ARGUMENT when the grid
  // does not give Start's fine grid or the rows differ from grid_h * grid_w.
  absl::Status StartTracking(const ContextFrame& keyframe, int grid_h,
                             int grid_w, int patch_size);

  // Step 0 for the next frame (its guide), before its vote: computes the
  // flow to the previous frame (Step reuses it), extends the track, and
  // returns the keyframe's context entry warped to this frame (valid until
  // the next call), or nullptr without track_keyframe.
  // Errors: FAILED_PRECONDITION before Start / StartTracking;
  // INVALID_ARGUMENT for a guide of another size.
  absl::StatusOr<const ContextFrame*> Track(const cv::Mat& guide);

  // Step 1 alone for the next frame (its guide), ahead of its Track and
  // Step, which reuse it: the flow u from this frame to the previous frame
  // of the pass (CV_32FC2 of fine_size(), in cells). Errors: as Step's for
  // the guide.
  absl::StatusOr<cv::Mat> FlowToPrevious(const cv::Mat& guide);

  // Steps 1-5 of the file comment for the next frame of the pass: its guide
  // and DINO's vote [grid_h * grid_w, C]. Returns S_t [fine cells, C].
  // Errors: FAILED_PRECONDITION before Start; INVALID_ARGUMENT when the
  // guide's size or the vote's channels differ from the keyframe's.
  absl::StatusOr<nn::RowMatrix> Step(const cv::Mat& guide,
                                     const nn::RowMatrix& vote, int grid_h,
                                     int grid_w);

  cv::Size fine_size() const { return fine_size_; }

 private:
  FlowGuidedPass(const FlowGuidedOptions& options, int num_classes);

  FlowGuidedOptions options_;
  int num_classes_;
  cv::Ptr<cv::DISOpticalFlow> flow_;
  cv::Size fine_size_;
  // The flow g_t -> g_{t-1} of the frame whose guide is `guide`, unless
  // FlowToPrevious or Track computed it already, for its Step.
  absl::Status ComputeFlow(const cv::Mat& guide);

  // `dis_flow` (CV_32FC2, on DIS's input) on the fine grid, in cells.
  cv::Mat OnFineGrid(const cv::Mat& dis_flow) const;

  // The previous frame's guide in 8 bits (DIS's input; the keyframe's
  // after Start) and its fused map.
  cv::Mat previous_u8_;
  nn::RowMatrix previous_;
  // ComputeFlow's result on the fine grid, the guide it was computed for,
  // DIS's own flow on its input (the warm start's) and the guide in 8 bits.
  cv::Mat flow_guide_, flow_field_, dis_flow_, current_u8_;
  // track_keyframe: the keyframe's context entry, its patch grid, the
  // track (CV_32FC2: keyframe fine coordinates of each fine cell of the
  // last frame) and the warped entry Track returned.
  ContextFrame keyframe_;
  int grid_h_ = 0, grid_w_ = 0, patch_size_ = 0;
  cv::Mat track_;
  ContextFrame tracked_;
};

// Label map at `output_size` from a fine map [fine.area(), C] covering the
// same image: each channel min-max normalised over the map (DINO's
// norm_mask; a channel whose max is 0 or flat stays 0), upsampled
// bilinearly (PyTorch's interpolate, align_corners = false: pixel x reads
// cell (x + 0.5) fine / output - 0.5, clamped to the grid), then the argmax
// per pixel (the first maximum), ids class_ids[c]. Bilinear rather than the
// nearest cell, as DINO upsamples its patch grid: boundaries fall where the
// classes' scores cross, not on the cells (measured on every clip of issue
// 19, docs/benchmarks.md "Issue 19: the flow method decodes bilinearly").
// Preconditions: soft.rows() == fine.area(), soft.cols() == class_ids.size()
// >= 1, ids 0..255.
cv::Mat DecodeFineLabels(const nn::RowMatrix& soft, cv::Size fine,
                         const std::vector<int>& class_ids,
                         cv::Size output_size);

}  // namespace transeg::propagation

#endif  // TRANSEG_CORE_PROPAGATION_FLOW_GUIDED_PASS_H_
