// File: client/io/demo_report.h
//
// The report `transeg demo` writes at the end of its loop: one HTML page
// plus the PNGs it shows — per sequence a contact sheet (frame | ground
// truth | prediction for a spread of frames, keyframes marked), the
// per-class IoU table and chart (or J and F for DAVIS objects), the
// keyframes ADS picked and, beside their score, that of evenly spaced
// keyframes; when the demo served a ViT, the mean CLS attention of one
// frame and its mask; and the time of every stage. Everything in it comes
// from what the server answered (picks, stored predictions, the Score
// reply), so the page shows what the services did, not a local rerun.
#ifndef TRANSEG_CLIENT_IO_DEMO_REPORT_H_
#define TRANSEG_CLIENT_IO_DEMO_REPORT_H_

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/data/ontology.h"
#include "opencv2/core.hpp"
#include "transeg/v1/segmentation.pb.h"

namespace transeg::client {

// The paper's attention figures of one frame (the mean over heads), as
// ExtractFeatures' attention_maps returned them.
struct DemoAttentionFigures {
  // The frame's index in the sequence.
  int64_t frame = 0;
  // The model that computed them (ExtractFeaturesResponse.model).
  std::string model;
  // The "mean" AttentionMap's heatmap_png and mask_png, as received.
  std::string heatmap_png;
  std::string mask_png;
};

struct DemoSequenceResult {
  std::string sequence_id;
  // Where the frames came from, for the reader ("synthetic, seed 1",
  // "DAVIS 2016 blackswan").
  std::string source;
  // Ontology of the label ids. Not owned; a built-in ontology.
  const data::Ontology* ontology = nullptr;
  // Model the server propagated with (FrameSegmentation.model).
  std::string model;
  // Keyframes chosen by SelectFrames, in pick order.
  std::vector<int64_t> keyframes;
  // Frames annotated before the run that were not picks (ascending): the
  // selection kept them as keyframes and chose `keyframes` around them, so
  // those are no fresh choice of K (and are propagated without them). Empty
  // on a fresh store, and on a re-run of the same demo.
  std::vector<int64_t> earlier_annotations;
  // Per frame, in index order: the frame (BGR), its ground-truth ids and the
  // server's predicted ids (CV_8UC1, frame size).
  std::vector<cv::Mat> frames;
  std::vector<cv::Mat> ground_truth;
  std::vector<cv::Mat> predictions;
  // The Score reply for the sequence.
  v1::ScoreReport score;
  // True when `score` holds J&F (DAVIS objects), false for mIoU.
  bool score_is_jf = false;
  // Set when the demo served a ViT (demo --model).
  std::optional<DemoAttentionFigures> attention;
  // The baseline: as many evenly spaced keyframes (i * n / K), propagated
  // and scored the same way, and its Score reply (same metric). Empty: no
  // baseline was run, and the report shows none.
  std::vector<int64_t> uniform_keyframes;
  v1::ScoreReport uniform_score;
};

struct StageTiming {
  std::string stage;
  double seconds = 0;
};

struct DemoReportOptions {
  // Rows of each contact sheet: frames spread evenly over the sequence,
  // keyframes included.
  int contact_rows = 6;
  // Contact sheets wider than this many pixels are scaled down to it.
  int max_contact_width = 1400;
};

// Writes `dir`/index.html, `dir`/<sequence>_contact.png, for mIoU
// results `dir`/<sequence>_iou.png, and for results with attention figures
// `dir`/<sequence>_attention.png and <sequence>_attention_mask.png (the
// received bytes). Creates `dir`.
// Errors: INVALID_ARGUMENT when a result's frames, ground truth and
// predictions differ in count or size, or it has no ontology; INTERNAL when
// a file cannot be written.
absl::Status WriteDemoReport(const std::vector<DemoSequenceResult>& results,
                             const std::vector<StageTiming>& timings,
                             const std::filesystem::path& dir,
                             const DemoReportOptions& options = {});

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_IO_DEMO_REPORT_H_
