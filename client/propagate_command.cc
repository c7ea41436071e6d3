// `transeg propagate`: DINO label propagation of keyframe masks to every frame
// of a folder (docs/cli-contract.md). Runs locally through core/propagation;
// the Propagate RPC over stored sequences comes with the services issue, and
// --server is not needed here.
#include <algorithm>
#include <cstdio>
#include <thread>

#include "client/command_support.h"
#include "client/commands.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/propagate_folder.h"
#include "core/util/status_macros.h"

namespace transeg::client {
namespace {

absl::Status Propagate(const CommandLine& line) {
  TRANSEG_ASSIGN_OR_RETURN(const std::string frames, line.Require("frames"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string masks, line.Require("masks"));
  TRANSEG_ASSIGN_OR_RETURN(const std::string out, line.Require("out"));
  propagation::PropagateFolderOptions options;
  if (line.Has("keyframes")) {
    TRANSEG_ASSIGN_OR_RETURN(
        options.keyframes, propagation::ParseKeyframes(line.Get("keyframes")));
  }
  TRANSEG_ASSIGN_OR_RETURN(options.mode, propagation::ParsePropagationMode(
                                             line.Get("mode", "forward")));
  if (line.Has("fusion")) {
    TRANSEG_ASSIGN_OR_RETURN(options.fusion,
                             propagation::ParseFusionRule(line.Get("fusion")));
  }
  options.ontology = line.Get("ontology", options.ontology);
  propagation::PropagationOptions& p = options.propagation;
  TRANSEG_ASSIGN_OR_RETURN(const int64_t short_side,
                           line.GetInt("short-side", options.short_side));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t topk, line.GetInt("topk", p.topk));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t n_last,
                           line.GetInt("n-last-frames", p.n_last_frames));
  TRANSEG_ASSIGN_OR_RETURN(const int64_t neighborhood,
                           line.GetInt("neighborhood", p.neighborhood));
  TRANSEG_ASSIGN_OR_RETURN(const double temperature,
                           line.GetDouble("temperature", p.temperature));
  TRANSEG_ASSIGN_OR_RETURN(
      const int64_t threads,
      line.GetInt("threads",
                  std::max(1u, std::thread::hardware_concurrency())));
  options.short_side = static_cast<int>(short_side);
  p.topk = static_cast<int>(topk);
  p.n_last_frames = static_cast<int>(n_last);
  p.neighborhood = static_cast<int>(neighborhood);
  p.temperature = static_cast<float>(temperature);
  p.num_threads = static_cast<int>(threads);

  TRANSEG_ASSIGN_OR_RETURN(
      const std::unique_ptr<features::FeatureExtractor> extractor,
      features::CreateFeatureExtractor(line.Get("model", "builtin")));
  TRANSEG_ASSIGN_OR_RETURN(
      const propagation::PropagateFolderResult result,
      propagation::PropagateFolder(frames, masks, out, *extractor, options));
  double confidence = 0;
  for (float c : result.confidence) confidence += c;
  std::printf(
      "%zu label maps written to %s (model %s, %zu keyframes, %zu classes, "
      "mean confidence %.3f)\n",
      result.outputs.size(), out.c_str(), extractor->name().c_str(),
      result.keyframes.size(), result.class_ids.size(),
      result.confidence.empty() ? 0.0 : confidence / result.confidence.size());
  return absl::OkStatus();
}

}  // namespace

int RunPropagate(const std::vector<std::string>& args) {
  const CommandSpec spec{
      "propagate",
      "--model FILE|builtin --frames DIR --masks DIR --out DIR [--keyframes "
      "0,12,40] [--mode forward|bidirectional] [...]",
      {
          {"model", "FILE|builtin",
           "ViT weights, or the builtin extractor (default)"},
          {"frames", "DIR", "frames (*.jpg, *.png), sorted by name"},
          {"masks", "DIR",
           "label PNGs of the keyframes, named like their frames"},
          {"out", "DIR", "one label PNG per frame, at the frame's resolution"},
          {"keyframes", "LIST", "keyframe indices, e.g. 0,12,40 (default 0)"},
          {"mode", "forward|bidirectional",
           "propagation direction (default forward)"},
          {"fusion", "distance|confidence",
           "bidirectional fusion (default distance)"},
          {"ontology", "NAME|FILE",
           "ids of the masks: davis (default), rellis, rugd, JSON"},
          {"short-side", "S", "short side of the feature resize (default 480)"},
          {"topk", "K", "sources kept per position (default 5)"},
          {"n-last-frames", "N", "previous frames in the context (default 7)"},
          {"neighborhood", "R", "window radius in patches (default 12)"},
          {"temperature", "T", "affinity temperature (default 0.1)"},
          {"threads", "N", "worker threads (default: all cores)"},
      }};
  return RunCommand(spec, args, Propagate);
}

}  // namespace transeg::client
