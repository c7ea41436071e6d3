// File: client/commands/local_propagation.h
//
// The body of `transeg propagate --frames` (../shared/docs/cli-contract.md;
// propagate_command.cc reads its flags) as one call on local files: a folder
// of frames, label PNGs for the keyframes, a folder of label PNGs out, one
// per frame, named like the frames (stem + ".png"), at the frames' original
// resolution, palette PNGs whose indices are the ids (the DAVIS palette for
// the "davis" ontology).
//
// The propagation itself is core's PropagateSequence
// (core/propagation/sequence_propagation.h, the file comment says what it
// computes), the code path the Propagate RPC shares; this file adds the
// folder layout: frames sorted by name, masks named like their frames, one
// PNG out per frame.
#ifndef TRANSEG_CLIENT_COMMANDS_LOCAL_PROPAGATION_H_
#define TRANSEG_CLIENT_COMMANDS_LOCAL_PROPAGATION_H_

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/data/ontology.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/propagation_kernel.h"
#include "core/propagation/sequence_propagation.h"

namespace transeg::client {

struct PropagateFolderOptions {
  // Keyframe indices into the frames sorted by name; empty means {0}.
  // Duplicates are ignored.
  std::vector<int> keyframes;
  // Short side S of the DAVIS resize for features.
  int short_side = 480;
  // DINO's parameters and the thread count.
  propagation::PropagationOptions propagation;
  // Forward batches or bidirectional fusion.
  propagation::PropagationMode mode = propagation::PropagationMode::kForward;
  // Fusion of the two directions in kBidirectional; temporal distance
  // measured marginally better on DAVIS (docs/benchmarks.md).
  propagation::FusionRule fusion = propagation::FusionRule::kTemporalDistance;
  // DINO's method or the flow-guided one, and the latter's parameters
  // (PropagateSequenceOptions).
  propagation::PropagationMethod method = propagation::PropagationMethod::kDino;
  propagation::FlowGuidedOptions flow;
  // Ontology the masks are read in ("davis", "rellis", "rugd", ... or a JSON
  // file, as Ontology::FromNameOrFile): ids outside it are an error, its
  // void ids carry no label, its palette colours the output PNGs.
  std::string ontology = "davis";
  // How masks are read (DAVIS-2016 {0,255} masks as object 1 by default).
  data::LabelReadOptions label_options;
};

struct PropagateFolderResult {
  // The written label PNGs, one per frame, in frame order.
  std::vector<std::filesystem::path> outputs;
  // Per frame: mean max-probability of its soft labels; 1 for keyframes.
  std::vector<float> confidence;
  // Per frame: SequenceFrame::disagreement (set for bidirectional frames
  // between two keyframes).
  std::vector<std::optional<float>> disagreement;
  // The keyframes used, ascending.
  std::vector<int> keyframes;
  // The label channels: ids present (and not void) in some keyframe.
  std::vector<int> class_ids;
};

// Runs the propagation described in the file comment, creating `out_dir`.
// Errors (each message names the frame or file):
//   NOT_FOUND: frames_dir, masks_dir or a keyframe's mask file missing;
//   INVALID_ARGUMENT: no frames, a keyframe index outside the sequence, a
//     mask whose size differs from its frame, ids outside the ontology, an
//     undecodable frame or mask, a keyframe mask with no non-void class,
//     bad options;
//   INTERNAL: an output file cannot be written.
absl::StatusOr<PropagateFolderResult> PropagateFolder(
    const std::filesystem::path& frames_dir,
    const std::filesystem::path& masks_dir,
    const std::filesystem::path& out_dir,
    const features::FeatureExtractor& extractor,
    const PropagateFolderOptions& options);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_COMMANDS_LOCAL_PROPAGATION_H_
