// File: client/commands/local_selection.h
//
// The body of `transeg select` (../shared/docs/cli-contract.md;
// select_command.cc reads its flags), both forms, as one call on local
// files over core/selection:
//   transeg select --features FILE.npy --budget K [--uncertainty FILE.npy
//                  --lambda L] [--first I] --json OUT
//   transeg select --model FILE|builtin --frames DIR --budget K --json OUT
// OUT is {"picks": [i0, i1, ...], "scores": [...]} in pick order; a score is
// the maximised eq. 3 value (0 for the first pick).
#ifndef TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_
#define TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_

#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/selection/fps.h"

namespace transeg::client {

struct SelectCommandOptions {
  // Form 1: float32 [N, d] descriptors (.npy). Exclusive with `model`.
  std::filesystem::path features;
  // Form 1: optional float32 [N] uncertainty E (.npy), weighted by lambda.
  std::filesystem::path uncertainty;
  // lambda_E of eq. 3; needs `uncertainty` when > 0.
  double lambda = 0.0;
  // Row of the first pick.
  int first = 0;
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

// Runs the selection and writes json_out; returns the picks.
// Errors: INVALID_ARGUMENT for both or neither form, a descriptor file that
// is not 2-D, an uncertainty file that is not [N], lambda > 0 without
// uncertainty, and those of selection::FarthestPointSampling; NOT_FOUND for
// missing files or folders; those of the model loaders; INTERNAL when OUT
// cannot be written.
absl::StatusOr<std::vector<selection::Pick>> RunSelectCommand(
    const SelectCommandOptions& options);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_LOCAL_SELECTION_H_
