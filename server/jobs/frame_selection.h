// File: server/jobs/frame_selection.h
//
// What SelectFrames computes, apart from streaming: a SelectionRequest (the
// wire's SelectRequest in core types, server/rpc/proto_convert.h) checked
// and resolved against the Store and the ServedModels, descriptors of
// every stored frame, the student's uncertainty when asked for, and core's
// selection: the predicted-error keyframes (the default, kPropagation:
// SelectPropagationKeyframes per sequence around its seeds, a global
// budget split by AllocateBudget, core/selection/propagation_keyframes.h)
// or SelectPerSequence / SelectGlobal (eq. 2 or eq. 3,
// core/selection/sequence_selection.h). Seeds of R_A: the sequence's picks
// of earlier rounds (in round and rank order), then its annotated frames;
// a sequence with none starts at first_index (kPropagation: only when set,
// as a pick of its own). Only new picks are returned. The caller stores
// them (Store::PutPicks) before acknowledging any.
//
// Students (DIVERSITY_UNCERTAINTY): the label-entropy student propagates
// the annotated masks of each sequence; the depth student (STUDENT_DEPTH)
// is trained per sequence on its R_A rows (seeds, or the first pick) with
// the patch features of the descriptor extractor (the builtin one for the
// DEPTH source) and the teacher sde model's pseudo-depth.
//
// Heavy: it decodes every frame of every sequence (twice with the
// uncertainty strategy). Run it on a worker thread, never on a gRPC
// callback thread.
#ifndef TRANSEG_SERVER_JOBS_FRAME_SELECTION_H_
#define TRANSEG_SERVER_JOBS_FRAME_SELECTION_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/store/store.h"

namespace transeg::server {

class ServedModels;  // server/models/model_directory.h

// lambda_E when SelectionRequest::lambda is 0 (unset): Hoyer's value.
inline constexpr double kDefaultSelectionLambda = 1000.0;

// A SelectFrames request (labelling.proto's SelectRequest documents each
// field), unchecked: SelectFramesFromStore checks it.
struct SelectionRequest {
  enum class Strategy { kPropagation, kDiversity, kDiversityUncertainty };
  enum class Descriptors { kBuiltin, kDepth, kVitCls, kVitPatchMean };
  enum class Student { kLabelEntropy, kDepth };

  std::vector<std::string> sequence_ids;
  // Exactly one of the two is > 0.
  int budget_per_sequence = 0;
  int global_budget = 0;
  Strategy strategy = Strategy::kPropagation;
  // lambda_E of eq. 3 with kDiversityUncertainty; 0: kDefaultSelectionLambda.
  // Must be 0 with kPropagation.
  double lambda = 0;
  Descriptors descriptors = Descriptors::kBuiltin;
  // The ViT or sde model of the descriptors; "" or "builtin" for kBuiltin.
  std::string model;
  int round = 0;
  // The first pick of a sequence without seeds; 0: its first stored frame
  // (kPropagation: no such pick).
  int64_t first_index = 0;
  // Unset: kLabelEntropy. Naming one needs kDiversityUncertainty.
  std::optional<Student> student;
  // The teacher of Student::kDepth; needs it.
  std::string depth_model;
};

// The wire's names (labelling.proto), which messages quote.
const char* WireName(SelectionRequest::Student student);
const char* WireName(SelectionRequest::Descriptors descriptors);

struct FrameSelection {
  // The round's new picks in pick order; rank is the position in it.
  std::vector<store::PickRecord> picks;
  // frames[k]: the stored frame of picks[k].
  std::vector<store::FrameRecord> frames;
};

// Runs the selection `request` describes. `cancelled` is polled between
// frames; when it returns true the work stops with CANCELLED.
// Errors (the offending sequence, frame or field named):
//   INVALID_ARGUMENT: no sequence or a repeated one; budgets negative or not
//     exactly one > 0; a budget larger than the frames not yet picked or
//     annotated, or a global budget below one pick for each sequence
//     without seeds; negative or non-finite lambda; negative round or
//     first_index; a model with the BUILTIN source, or none with a VIT_*
//     source; none with the
//     DEPTH source while the server serves sde models; a model of the
//     wrong kind for the source or as depth_model (model and kind named);
//     a student with DIVERSITY or PROPAGATION, a nonzero lambda with
//     PROPAGATION, a depth_model without STUDENT_DEPTH;
//   NOT_FOUND: unknown sequence or model (the models of the kind listed);
//   OUT_OF_RANGE: first_index is not a stored frame of a sequence that
//     needs a first pick;
//   FAILED_PRECONDITION: the label-entropy student for a sequence without
//     annotated frames or whose masks hold no non-void class; DEPTH on a
//     server serving no sde model; STUDENT_DEPTH without a teacher (neither
//     depth_model nor the DEPTH source's model set);
//   CANCELLED: `cancelled` returned true;
//   those of the store (DATA_LOSS for a corrupt frame) and of decoding.
// Thread-safe: `store` and `models` are only read.
absl::StatusOr<FrameSelection> SelectFramesFromStore(
    const store::Store& store, const ServedModels& models,
    const SelectionRequest& request, const std::function<bool()>& cancelled);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_JOBS_FRAME_SELECTION_H_
