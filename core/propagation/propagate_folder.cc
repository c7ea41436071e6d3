// File: core/propagation/propagate_folder.cc
#include "core/propagation/propagate_folder.h"

#include <algorithm>
#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/data/datasets.h"
#include "core/data/label_png.h"
#include "core/io/image.h"
#include "core/propagation/label_propagator.h"
#include "core/util/status_macros.h"
#include "core/vit/preprocess.h"
#include "opencv2/imgproc.hpp"

namespace transeg::propagation {
namespace {

namespace fs = std::filesystem;

// One sequence being propagated: frame paths, the extractor and the resize.
class Sequence {
 public:
  Sequence(std::vector<data::Sample> samples,
           const features::FeatureExtractor& extractor, int short_side)
      : samples_(std::move(samples)),
        extractor_(extractor),
        short_side_(short_side) {}

  int size() const { return static_cast<int>(samples_.size()); }
  const data::Sample& sample(int t) const { return samples_[t]; }

  // Original size of frame t and its features at the DAVIS resize.
  absl::Status Load(int t, cv::Size* size,
                    features::FeatureMap* features) const {
    TRANSEG_ASSIGN_OR_RETURN(cv::Mat bgr, io::ReadImageFile(samples_[t].image));
    *size = bgr.size();
    const cv::Size target =
        vit::DavisResizeTarget(bgr.rows, bgr.cols, short_side_);
    if (target.width < extractor_.patch_size() ||
        target.height < extractor_.patch_size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "frame ", samples_[t].image.string(), ": resize to short side ",
          short_side_, " leaves less than one patch"));
    }
    cv::Mat resized;
    try {
      cv::resize(bgr, resized, target, 0, 0, cv::INTER_LINEAR);
    } catch (const cv::Exception& e) {
      return absl::InvalidArgumentError(absl::StrCat(
          "frame ", samples_[t].image.string(), ": resize failed: ", e.what()));
    }
    absl::StatusOr<features::FeatureMap> map = extractor_.Extract(resized);
    if (!map.ok()) {
      return absl::Status(map.status().code(),
                          absl::StrCat("frame ", samples_[t].image.string(),
                                       ": ", map.status().message()));
    }
    *features = std::move(*map);
    return absl::OkStatus();
  }

 private:
  std::vector<data::Sample> samples_;
  const features::FeatureExtractor& extractor_;
  int short_side_;
};

struct Keyframe {
  int index = 0;
  cv::Mat labels;  // CV_8UC1 at the frame's original size.
  features::FeatureMap features;
};

}  // namespace

nn::RowMatrix FuseSoftLabels(const nn::RowMatrix& f, const nn::RowMatrix& b,
                             FusionRule rule, float forward_weight) {
  if (rule == FusionRule::kTemporalDistance) {
    return forward_weight * f + (1.0f - forward_weight) * b;
  }
  nn::RowMatrix out(f.rows(), f.cols());
  for (Eigen::Index i = 0; i < f.rows(); ++i) {
    const float cf = f.row(i).maxCoeff();
    const float cb = b.row(i).maxCoeff();
    const float total = cf + cb;
    if (total > 0.0f) {
      out.row(i) = (cf * f.row(i) + cb * b.row(i)) / total;
    } else {
      out.row(i).setZero();
    }
  }
  return out;
}

absl::StatusOr<PropagationMode> ParsePropagationMode(const std::string& text) {
  if (text == "forward") return PropagationMode::kForward;
  if (text == "bidirectional") return PropagationMode::kBidirectional;
  return absl::InvalidArgumentError(
      absl::StrCat("--mode '", text, "': expected forward or bidirectional"));
}

absl::StatusOr<FusionRule> ParseFusionRule(const std::string& text) {
  if (text == "distance") return FusionRule::kTemporalDistance;
  if (text == "confidence") return FusionRule::kConfidence;
  return absl::InvalidArgumentError(
      absl::StrCat("fusion '", text, "': expected distance or confidence"));
}

absl::StatusOr<std::vector<int>> ParseKeyframes(const std::string& text) {
  std::vector<int> out;
  for (absl::string_view part : absl::StrSplit(text, ',')) {
    int value = 0;
    if (!absl::SimpleAtoi(part, &value) || value < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("--keyframes '", text, "': '", std::string(part),
                       "' is not a frame index >= 0"));
    }
    out.push_back(value);
  }
  if (out.empty()) {
    return absl::InvalidArgumentError("--keyframes: empty list");
  }
  return out;
}

absl::StatusOr<PropagateFolderResult> PropagateFolder(
    const fs::path& frames_dir, const fs::path& masks_dir,
    const fs::path& out_dir, const features::FeatureExtractor& extractor,
    const PropagateFolderOptions& options) {
  TRANSEG_RETURN_IF_ERROR(ValidatePropagationOptions(options.propagation));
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
  const Sequence sequence(std::move(samples), extractor, options.short_side);
  const int num_frames = sequence.size();

  PropagateFolderResult result;
  result.keyframes =
      options.keyframes.empty() ? std::vector<int>{0} : options.keyframes;
  std::sort(result.keyframes.begin(), result.keyframes.end());
  result.keyframes.erase(
      std::unique(result.keyframes.begin(), result.keyframes.end()),
      result.keyframes.end());
  for (int k : result.keyframes) {
    if (k < 0 || k >= num_frames) {
      return absl::InvalidArgumentError(absl::StrCat(
          "keyframe ", k, " is outside the sequence: ", frames_dir.string(),
          " has ", num_frames, " frames (0..", num_frames - 1, ")"));
    }
  }

  // Keyframes: masks (checked against their frames) and features.
  std::vector<Keyframe> keyframes;
  std::vector<bool> is_void(256, false);
  for (int id = 0; id < 256; ++id) is_void[id] = ontology.IsIgnored(id);
  std::vector<bool> present(256, false);
  for (int k : result.keyframes) {
    Keyframe key;
    key.index = k;
    const fs::path mask_path = masks_dir / (sequence.sample(k).stem + ".png");
    if (!fs::exists(mask_path)) {
      return absl::NotFoundError(absl::StrCat(
          "mask ", mask_path.string(), " of keyframe ", k, " (frame ",
          sequence.sample(k).image.filename().string(), ") not found"));
    }
    TRANSEG_ASSIGN_OR_RETURN(
        key.labels,
        data::ReadLabelMap(mask_path, ontology, options.label_options));
    cv::Size frame_size;
    TRANSEG_RETURN_IF_ERROR(sequence.Load(k, &frame_size, &key.features));
    if (key.labels.size() != frame_size) {
      return absl::InvalidArgumentError(absl::StrCat(
          "mask ", mask_path.string(), " is ", key.labels.cols, "x",
          key.labels.rows, " but its frame ", sequence.sample(k).image.string(),
          " is ", frame_size.width, "x", frame_size.height));
    }
    const cv::Mat grid = ResizeLabelsNearest(
        key.labels, cv::Size(key.features.grid_w, key.features.grid_h));
    const std::vector<int> ids = PresentClassIds(grid, is_void);
    if (ids.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("mask ", mask_path.string(),
                       " holds no non-void class at the feature resolution"));
    }
    for (int id : ids) present[id] = true;
    keyframes.push_back(std::move(key));
  }
  for (int id = 0; id < 256; ++id) {
    if (present[id]) result.class_ids.push_back(id);
  }
  TRANSEG_ASSIGN_OR_RETURN(
      std::unique_ptr<LabelPropagator> propagator,
      LabelPropagator::Create(options.propagation, result.class_ids));

  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) {
    return absl::InternalError(
        absl::StrCat("cannot create ", out_dir.string(), ": ", ec.message()));
  }
  const std::vector<data::Rgb> palette = ontology.Palette();
  result.outputs.resize(num_frames);
  result.confidence.assign(num_frames, 0.0f);
  auto write = [&](int t, const cv::Mat& labels, float confidence) {
    result.outputs[t] = out_dir / (sequence.sample(t).stem + ".png");
    result.confidence[t] = confidence;
    return data::WriteIndexedPng(result.outputs[t], labels, palette);
  };
  // Propagates from `key` over frames `from`, from+step, ... (excluding
  // `stop`), handing each frame's soft map and size to `sink`.
  auto run = [&](const Keyframe& key, int from, int stop, int step,
                 const std::function<absl::Status(int, nn::RowMatrix,
                                                  cv::Size)>& sink) {
    TRANSEG_RETURN_IF_ERROR(propagator->SetKeyframe(key.features, key.labels));
    for (int t = from; t != stop; t += step) {
      cv::Size size;
      features::FeatureMap map;
      TRANSEG_RETURN_IF_ERROR(sequence.Load(t, &size, &map));
      absl::StatusOr<nn::RowMatrix> soft = propagator->PushSoft(map);
      if (!soft.ok()) {
        return absl::Status(
            soft.status().code(),
            absl::StrCat("frame ", sequence.sample(t).image.string(), ": ",
                         soft.status().message()));
      }
      TRANSEG_RETURN_IF_ERROR(sink(t, std::move(*soft), size));
    }
    return absl::OkStatus();
  };
  auto decode_and_write = [&](int t, nn::RowMatrix soft, cv::Size size) {
    return write(t, propagator->Decode(soft, size), MeanMaxProbability(soft));
  };

  for (const Keyframe& key : keyframes) {
    TRANSEG_RETURN_IF_ERROR(write(key.index, key.labels, 1.0f));
  }
  // Frames before the first keyframe: backward from it.
  TRANSEG_RETURN_IF_ERROR(run(keyframes.front(), keyframes.front().index - 1,
                              -1, -1, decode_and_write));
  for (size_t i = 0; i < keyframes.size(); ++i) {
    const Keyframe& k1 = keyframes[i];
    const bool last = i + 1 == keyframes.size();
    const int end = last ? num_frames : keyframes[i + 1].index;
    if (last || options.mode == PropagationMode::kForward) {
      TRANSEG_RETURN_IF_ERROR(run(k1, k1.index + 1, end, 1, decode_and_write));
      continue;
    }
    const Keyframe& k2 = keyframes[i + 1];
    std::vector<nn::RowMatrix> forward(end - k1.index);
    TRANSEG_RETURN_IF_ERROR(
        run(k1, k1.index + 1, end, 1, [&](int t, nn::RowMatrix soft, cv::Size) {
          forward[t - k1.index] = std::move(soft);
          return absl::OkStatus();
        }));
    const float span = static_cast<float>(k2.index - k1.index);
    TRANSEG_RETURN_IF_ERROR(
        run(k2, k2.index - 1, k1.index, -1,
            [&](int t, nn::RowMatrix soft, cv::Size size) {
              const float forward_weight = (k2.index - t) / span;
              nn::RowMatrix fused = FuseSoftLabels(
                  forward[t - k1.index], soft, options.fusion, forward_weight);
              forward[t - k1.index] = nn::RowMatrix();
              return decode_and_write(t, std::move(fused), size);
            }));
  }
  return result;
}

}  // namespace transeg::propagation
