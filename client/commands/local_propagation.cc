// File: client/commands/local_propagation.cc
#include "client/commands/local_propagation.h"

#include <algorithm>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/data/datasets.h"
#include "core/data/label_png.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;
using propagation::FrameSource;
using propagation::KeyframeLabels;
using propagation::PropagateSequenceOptions;
using propagation::PropagateSequenceSummary;
using propagation::SequenceFrame;
using propagation::SequenceSink;

// The frames of a folder, sorted by name.
class FolderFrames final : public FrameSource {
 public:
  explicit FolderFrames(std::vector<data::Sample> samples)
      : samples_(std::move(samples)) {}

  int size() const override { return static_cast<int>(samples_.size()); }
  absl::StatusOr<cv::Mat> Read(int t) const override {
    return io::ReadImageFile(samples_[t].image);
  }
  std::string Name(int t) const override { return samples_[t].image.string(); }

  const data::Sample& sample(int t) const { return samples_[t]; }

 private:
  std::vector<data::Sample> samples_;
};

// Writes each frame as a palette PNG named like its frame.
class FolderWriter final : public SequenceSink {
 public:
  FolderWriter(const FolderFrames& frames, const fs::path& out_dir,
               std::vector<data::Rgb> palette, PropagateFolderResult* result)
      : frames_(frames),
        out_dir_(out_dir),
        palette_(std::move(palette)),
        result_(result) {}

  absl::Status BeforeFrame() override { return absl::OkStatus(); }
  absl::Status Write(SequenceFrame frame) override {
    const fs::path path =
        out_dir_ / (frames_.sample(frame.position).stem + ".png");
    TRANSEG_RETURN_IF_ERROR(
        data::WriteIndexedPng(path, frame.labels, palette_));
    result_->outputs.push_back(path);
    result_->confidence.push_back(frame.confidence);
    result_->disagreement.push_back(frame.disagreement);
    return absl::OkStatus();
  }

 private:
  const FolderFrames& frames_;
  const fs::path out_dir_;
  const std::vector<data::Rgb> palette_;
  PropagateFolderResult* const result_;
};

}  // namespace

absl::StatusOr<PropagateFolderResult> PropagateFolder(
    const fs::path& frames_dir, const fs::path& masks_dir,
    const fs::path& out_dir, const features::FeatureExtractor& extractor,
    const PropagateFolderOptions& options) {
  TRANSEG_RETURN_IF_ERROR(
      propagation::ValidatePropagationOptions(options.propagation));
  if (options.short_side < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("--short-side ", options.short_side, " must be >= 1"));
  }
  TRANSEG_ASSIGN_OR_RETURN(data::Ontology ontology,
                           data::Ontology::FromNameOrFile(options.ontology));
  if (!fs::is_directory(masks_dir)) {
    return absl::NotFoundError(
        absl::StrCat("masks folder ", masks_dir.string(), " not found"));
  }
  TRANSEG_ASSIGN_OR_RETURN(std::vector<data::Sample> samples,
                           data::ListFrameFolder(frames_dir));
  const FolderFrames frames(std::move(samples));
  const int num_frames = frames.size();

  std::vector<int> indices =
      options.keyframes.empty() ? std::vector<int>{0} : options.keyframes;
  std::sort(indices.begin(), indices.end());
  indices.erase(std::unique(indices.begin(), indices.end()), indices.end());
  std::vector<KeyframeLabels> keyframes;
  for (int k : indices) {
    if (k < 0 || k >= num_frames) {
      return absl::InvalidArgumentError(absl::StrCat(
          "keyframe ", k, " is outside the sequence: ", frames_dir.string(),
          " has ", num_frames, " frames (0..", num_frames - 1, ")"));
    }
    const fs::path mask_path = masks_dir / (frames.sample(k).stem + ".png");
    if (!fs::exists(mask_path)) {
      return absl::NotFoundError(absl::StrCat(
          "mask ", mask_path.string(), " of keyframe ", k, " (frame ",
          frames.sample(k).image.filename().string(), ") not found"));
    }
    KeyframeLabels key;
    key.position = k;
    key.name = mask_path.string();
    TRANSEG_ASSIGN_OR_RETURN(
        key.labels,
        data::ReadLabelMap(mask_path, ontology, options.label_options));
    keyframes.push_back(std::move(key));
  }

  TRANSEG_RETURN_IF_ERROR(io::CreateDirectories(out_dir));
  PropagateFolderResult result;
  FolderWriter writer(frames, out_dir, ontology.Palette(), &result);
  PropagateSequenceOptions sequence_options;
  sequence_options.short_side = options.short_side;
  sequence_options.propagation = options.propagation;
  sequence_options.mode = options.mode;
  sequence_options.fusion = options.fusion;
  sequence_options.method = options.method;
  sequence_options.flow = options.flow;
  TRANSEG_ASSIGN_OR_RETURN(
      PropagateSequenceSummary summary,
      propagation::PropagateSequence(frames, std::move(keyframes), ontology,
                                     extractor, sequence_options, writer));
  result.keyframes = std::move(summary.keyframes);
  result.class_ids = std::move(summary.class_ids);
  return result;
}

}  // namespace transeg::client
