// `transeg select`: automatic data selection (farthest point sampling with
// optional uncertainty, eq. 2 / eq. 3 of the design, by default as the CLI
// contract says; or the keyframes of least predicted propagation error with
// --strategy propagation) over descriptors in a
// .npy file or computed from a folder of frames (docs/cli-contract.md).
// Runs locally (local_selection.h); SelectFrames over stored sequences is
// the LabellingService's job, and --server is not needed here.
#include <cstdio>

#include "client/commands/command_support.h"
#include "client/commands/commands.h"
#include "client/commands/local_selection.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Select(const CommandLine& line) {
  if (!line.Has("budget")) {
    return absl::InvalidArgumentError("--budget is required");
  }
  SelectCommandOptions options;
  options.features = line.Get("features");
  options.uncertainty = line.Get("uncertainty");
  options.model = line.Get("model");
  options.frames = line.Get("frames");
  TRANSEG_ASSIGN_OR_RETURN(options.lambda, line.GetDouble("lambda", 0.0));
  if (line.Has("strategy")) {
    TRANSEG_ASSIGN_OR_RETURN(options.strategy,
                             ParseSelectStrategy(line.Get("strategy")));
  }
  TRANSEG_ASSIGN_OR_RETURN(const int64_t budget, line.GetInt("budget", 0));
  TRANSEG_ASSIGN_OR_RETURN(const std::string json, line.Require("json"));
  if (line.Has("first")) {
    TRANSEG_ASSIGN_OR_RETURN(const int64_t first, line.GetInt("first", 0));
    options.first = static_cast<int>(first);
  }
  options.budget = static_cast<int>(budget);
  options.json_out = json;
  TRANSEG_ASSIGN_OR_RETURN(options.num_threads, ThreadsFlag(line));
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<selection::Pick> picks,
                           RunSelectCommand(options));
  std::printf("%zu picks written to %s\n", picks.size(), json.c_str());
  return absl::OkStatus();
}

}  // namespace

int RunSelect(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "select",
      "(--features FILE.npy [--uncertainty FILE.npy --lambda L] | "
      "--model FILE|builtin --frames DIR) --budget K [--first I] "
      "[--strategy propagation|diversity|diversity_uncertainty] --json OUT",
      {
          {"strategy", "NAME",
           "diversity (eq. 2; the default without --uncertainty), "
           "diversity_uncertainty (eq. 3; the default with --uncertainty) "
           "or propagation (least predicted propagation error)"},
          {"features", "FILE.npy",
           "float32 [N, d] descriptors, one row per frame"},
          {"uncertainty", "FILE.npy", "float32 [N] per-frame uncertainty E"},
          {"lambda", "L", "weight of the uncertainty (eq. 3)"},
          {"first", "I",
           "index of the first pick (diversity default 0; propagation: a "
           "pick the others are chosen around, default none)"},
          {"model", "FILE|builtin", "descriptors from a model over --frames"},
          {"frames", "DIR", "folder of frames (*.jpg, *.png, sorted by name)"},
          {"budget", "K", "frames to pick"},
          {"json", "OUT", "writes {\"picks\": [...], \"scores\": [...]}"},
          ThreadsFlagSpec("worker threads"),
      }};
  return RunCommand(spec, args, Select);
}

}  // namespace transeg::client
