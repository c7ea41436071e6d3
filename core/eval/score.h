// File: core/eval/score.h
//
// Scoring of label folders against ground-truth folders: the engine behind
// `transeg score` (docs/cli-contract.md) and the Score RPC. Reads label
// PNGs with core/data, accumulates with ConfusionMatrix (mIoU) or
// SemiSupervisedSequence (DAVIS J&F) on several threads, and renders the
// results as a readable table and as JSON.
#ifndef TRANSEG_CORE_EVAL_SCORE_H_
#define TRANSEG_CORE_EVAL_SCORE_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/eval/confusion_matrix.h"
#include "core/eval/davis.h"

namespace transeg::eval {

struct ScoreOptions {
  // Worker threads; 0 means std::thread::hardware_concurrency().
  int num_threads = 0;
  // How label files are read (DAVIS-2016 {0,255} masks as one object).
  data::LabelReadOptions label_options;
};

struct MiouReport {
  // The ontology scored against (names the classes of `scores`).
  data::Ontology ontology;
  // Ground-truth files scored.
  int files = 0;
  SegmentationScores scores;
};

// Scores every ground-truth PNG under `gt_dir` (recursively) against the
// prediction with the same relative path under `pred_dir`, or failing that
// the same file name directly in `pred_dir`. One confusion matrix over all
// files; the ontology's ignore ids are void. Memory holds one image pair
// per thread.
// Errors: NOT_FOUND (a directory, or a prediction for some GT file, is
// missing; the file is named), INVALID_ARGUMENT (no GT files, unreadable
// labels, ids outside the ontology).
absl::StatusOr<MiouReport> ScoreSegmentation(
    const std::filesystem::path& pred_dir, const std::filesystem::path& gt_dir,
    const data::Ontology& ontology, const ScoreOptions& options = {});

struct JfReport {
  // Every object of every sequence, sequences in name order.
  std::vector<ObjectResult> objects;
  DavisSummary summary;
  int sequences = 0;
};

// DAVIS semi-supervised scoring. `gt_dir` is one sequence (PNG frames) or a
// folder of sequences (e.g. Annotations/480p); `pred_dir` mirrors it.
// Frames pair by file name in sorted order; predictions are needed for
// frames 1..N-2 only, as the official evaluation reads them.
// Errors: NOT_FOUND (a directory or needed prediction is missing),
// INVALID_ARGUMENT (no sequences, a sequence under 3 frames, unreadable
// labels, a prediction id above the object count).
absl::StatusOr<JfReport> ScoreVideoObjects(
    const std::filesystem::path& pred_dir, const std::filesystem::path& gt_dir,
    const ScoreOptions& options = {});

// Human-readable tables (fixed-width columns, one class / object a line,
// the summary last).
std::string FormatTable(const MiouReport& report);
std::string FormatTable(const JfReport& report);

// JSON as the CLI contract fixes it:
//   {"metric":"miou","miou":x,"per_class":{"name":iou,...},"present":[names],
//    "pixel_accuracy":x,"fw_iou":x,"classes":[{id,name,iou,tp,fp,fn,present}]}
//   {"metric":"jf","J&F":x,"J":{"mean","recall","decay"},"F":{...},
//    "per_object":[{"name","J":{...},"F":{...}}]}
// Absent classes have "iou": null in "classes" and are left out of
// "per_class".
std::string ToJson(const MiouReport& report);
std::string ToJson(const JfReport& report);

}  // namespace transeg::eval

#endif  // TRANSEG_CORE_EVAL_SCORE_H_
