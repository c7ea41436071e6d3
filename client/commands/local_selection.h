// File: client/commands/local_selection.h
//
// The body of `transeg select` (../shared/docs/cli-contract.md;
// select_command.cc reads its flags), both forms, as one call on local
// files over core/selection:
//   transeg select --features FILE.npy --budget K [--uncertainty FILE.npy
//                  --lambda L] [--first I] [--strategy S] --json OUT
//   transeg select --model FILE|builtin --frames DIR --budget K
//                  [--first I] [--strategy S] --json OUT
// Strategies: diversity (eq. 2, farthest point sampling; the default
// without --uncertainty), diversity_uncertainty (eq. 3, the default with
// --uncertainty) and propagation (the K keyframes of least predicted
// propagation error, SelectPropagationKeyframes). The defaults are the CLI
// contract's; the service's SelectFrames defaults to propagation.
// OUT is {"picks": [i0, i1, ...], "scores": [...]} in pick order: for the
// FPS strategies a score is the maximised eq. 3 value (0 for the first
// pick); for propagation the picks are ascending and every score is the
// predicted propagation error of the whole set (the minimised objective).
#ifndef TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_
#define TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/selection/fps.h"

namespace transeg::client {

enum class SelectStrategy { kPropagation, kDiversity, kDiversityUncertainty };

// "propagation", "diversity", "diversity_uncertainty".
// Errors: INVALID_ARGUMENT naming the value.
absl::StatusOr<SelectStrategy> ParseSelectStrategy(const std::string& text);

struct SelectCommandOptions {
  // Unset: kDiversityUncertainty when `uncertainty` is given, else
  // kDiversity.
  std::optional<SelectStrategy> strategy;
  // Form 1: float32 [N, d] descriptors (.npy). Exclusive with `model`.
  std::filesystem::path features;
  // Form 1: optional float32 [N] uncertainty E (.npy), weighted by lambda.
  std::filesystem::path uncertainty;
  // lambda_E of eq. 3; needs `uncertainty` when > 0.
  double lambda = 0.0;
  // Row of the first pick: FPS starts there (unset: row 0); propagation
  // makes it one of the picks and chooses the others around it (unset:
  // every pick is the DP's).
  std::optional<int> first;
  // Form 2: "builtin" (the weight-free extractor's global descriptor), a ViT
  // weight file (CLS token) or an SDE config .json (pooled depth-network
  // features, core/sde). Descriptors are standardised per channel.
  std::string model;
  // Form 2: a folder of frames (*.jpg, *.jpeg, *.png, sorted by name).
  std::filesystem::path frames;
  // Frames to pick (K).
  int budget = 0;
  // Where the JSON result goes (replaced).
  std::filesystem::path json_out;
  // Threads for descriptors and the min-distance updates.
  int num_threads = 1;
};

// Runs the selection and writes json_out; returns the picks (propagation:
// diversity and uncertainty 0, score the predicted error).
// Errors: INVALID_ARGUMENT for both or neither form, a descriptor file that
// is not 2-D, an uncertainty file that is not [N], lambda > 0 without
// uncertainty, uncertainty with a strategy other than diversity_uncertainty
// or diversity_uncertainty without it, and those of
// selection::FarthestPointSampling and SelectPropagationKeyframes (a budget
// above N among them); NOT_FOUND for missing files or folders; those of
// the model loaders; INTERNAL when OUT cannot be written.
absl::StatusOr<std::vector<selection::Pick>> RunSelectCommand(
    const SelectCommandOptions& options);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_
