// File: core/data/synthetic.h
//
// Seeded, deterministic off-road sequences with per-frame ground truth in
// the RELLIS-3D raw ontology and metric depth, for tests, benchmarks and the
// demo. A camera drives along a trail through a procedurally generated world:
// textured ground (grass, dirt, mud, puddles), a tree line under the sky, and
// objects standing on the ground (trees, bushes, rubble, logs, fences,
// barriers, poles, vehicles, people). People and vehicles move, so they
// occlude what is behind them; lighting drifts over time. Rare classes are
// rare on purpose, as in RELLIS-3D: most pixels are grass, trees and sky.
//
// The world is a pure function of (seed, difficulty): any frame can be
// rendered on its own, in any order, from any thread, with identical bytes.
#ifndef TRANSEG_CORE_DATA_SYNTHETIC_H_
#define TRANSEG_CORE_DATA_SYNTHETIC_H_

#include <cstdint>
#include <filesystem>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "opencv2/core.hpp"

namespace transeg::data {

struct SyntheticOptions {
  // Frames in the sequence (1..100000).
  int num_frames = 60;
  // Frame size in pixels (32..4096 each).
  int width = 480;
  int height = 320;
  // 0 (easy) .. 1 (hard): camera speed and sway, object density, lighting
  // change, moving occluders and sensor noise all grow with it.
  double difficulty = 0.5;
  // Seed of the world; equal seeds give byte-identical sequences.
  std::uint64_t seed = 1;
};

struct SyntheticFrame {
  // The rendered colour frame, CV_8UC3, BGR.
  cv::Mat image;
  // Ground truth, CV_8UC1, RELLIS-3D raw ids (Ontology::Rellis3d()).
  cv::Mat labels;
  // Z-depth in metres along the optical axis, CV_32FC1; 0 on sky.
  cv::Mat depth;
};

// A generated sequence. Immutable and thread-safe; copyable.
class SyntheticSequence {
 public:
  // Errors: INVALID_ARGUMENT when an option is outside its range.
  static absl::StatusOr<SyntheticSequence> Create(
      const SyntheticOptions& options);

  // Renders frame `index`. Errors: OUT_OF_RANGE when index is not in
  // 0..num_frames-1.
  absl::StatusOr<SyntheticFrame> Frame(int index) const;

  const SyntheticOptions& options() const { return options_; }
  int num_frames() const { return options_.num_frames; }

 private:
  explicit SyntheticSequence(const SyntheticOptions& options)
      : options_(options) {}

  SyntheticOptions options_;
};

// Writes every frame under `dir`: images/NNNNN.png (colour),
// labels/NNNNN.png (palette PNG, RELLIS-3D ids and colours) and
// depth/NNNNN.png (16-bit, millimetres, saturating at 65.535 m; 0 on sky).
// Errors: INTERNAL when a folder or file cannot be written.
absl::Status WriteSyntheticSequence(const SyntheticSequence& sequence,
                                    const std::filesystem::path& dir);

}  // namespace transeg::data

#endif  // TRANSEG_CORE_DATA_SYNTHETIC_H_
