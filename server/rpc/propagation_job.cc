// File: server/rpc/propagation_job.cc
#include "server/rpc/propagation_job.h"

#include <algorithm>
#include <limits>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/ontology.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/image.h"
#include "core/propagation/sequence_propagation.h"
#include "core/store/store.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "server/jobs/stored_propagation.h"
#include "transeg/v1/segmentation.pb.h"

namespace transeg::server {
namespace {

// A request parameter: 0 gives the default, negative values are refused.
template <typename T>
absl::StatusOr<T> Parameter(const char* name, T value, T default_value) {
  if (value < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, " ", value, " is negative (0 = the default ",
                     default_value, ")"));
  }
  return value == 0 ? default_value : value;
}

// The run's options; an unspecified method is `extractor`'s default.
absl::StatusOr<propagation::PropagateSequenceOptions> ToOptions(
    const v1::PropagateRequest& request,
    const features::FeatureExtractor& extractor) {
  propagation::PropagateSequenceOptions options;
  switch (request.mode()) {
    case v1::PROPAGATION_MODE_UNSPECIFIED:
    case v1::PROPAGATION_MODE_FORWARD:
      options.mode = propagation::PropagationMode::kForward;
      break;
    case v1::PROPAGATION_MODE_BIDIRECTIONAL:
      options.mode = propagation::PropagationMode::kBidirectional;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unknown propagation mode ", request.mode()));
  }
  switch (request.method()) {
    case v1::PROPAGATION_METHOD_UNSPECIFIED:
      options.method = propagation::DefaultPropagationMethod(extractor);
      break;
    case v1::PROPAGATION_METHOD_DINO:
      options.method = propagation::PropagationMethod::kDino;
      break;
    case v1::PROPAGATION_METHOD_FLOW_GUIDED:
      options.method = propagation::PropagationMethod::kFlowGuided;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unknown propagation method ", request.method()));
  }
  propagation::PropagationOptions& p = options.propagation;
  TRANSEG_ASSIGN_OR_RETURN(
      options.short_side,
      Parameter("short_side", request.short_side(), options.short_side));
  TRANSEG_ASSIGN_OR_RETURN(p.topk, Parameter("topk", request.topk(), p.topk));
  TRANSEG_ASSIGN_OR_RETURN(
      p.n_last_frames,
      Parameter("n_last_frames", request.n_last_frames(), p.n_last_frames));
  TRANSEG_ASSIGN_OR_RETURN(
      p.neighborhood,
      Parameter("neighborhood", request.neighborhood(), p.neighborhood));
  TRANSEG_ASSIGN_OR_RETURN(const double temperature,
                           Parameter("temperature", request.temperature(),
                                     static_cast<double>(p.temperature)));
  p.temperature = static_cast<float>(temperature);
  p.num_threads =
      static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return options;
}

// Stores each result, then records its message as the job's next event.
class PredictionSink final : public propagation::SequenceSink {
 public:
  PredictionSink(store::Store& store, ServerMetrics& metrics,
                 JobContext& context, const StoredFrames& frames,
                 std::string model, std::string ontology, const char* mode)
      : store_(store),
        metrics_(metrics),
        context_(context),
        frames_(frames),
        model_(std::move(model)),
        ontology_(std::move(ontology)),
        mode_(mode) {}

  absl::Status BeforeFrame() override {
    return context_.stopped() ? context_.stop_status() : absl::OkStatus();
  }

  absl::Status Write(propagation::SequenceFrame frame) override {
    const store::FrameRecord& record = frames_.record(frame.position);
    std::vector<uint8_t> png;
    try {
      if (!cv::imencode(".png", frame.labels, png)) {
        return absl::InternalError(absl::StrCat("cannot encode the labels of ",
                                                frames_.Name(frame.position)));
      }
    } catch (const cv::Exception& e) {
      return absl::InternalError(absl::StrCat("cannot encode the labels of ",
                                              frames_.Name(frame.position),
                                              ": ", e.what()));
    }
    store::MaskUpload upload;
    upload.sequence_id = record.sequence_id;
    upload.index = record.index;
    upload.kind = store::MaskKind::kPrediction;
    upload.png.assign(png.begin(), png.end());
    upload.ontology = ontology_;
    upload.author = model_;
    upload.confidence = std::clamp<double>(frame.confidence, 0.0, 1.0);
    // Durable before any follower hears of it.
    TRANSEG_ASSIGN_OR_RETURN(const store::MaskOutcome outcome,
                             store_.PutMask(upload));
    if (outcome != store::MaskOutcome::kUnchanged) {
      metrics_.AddStoredMask(store::MaskKindName(store::MaskKind::kPrediction));
    }
    metrics_.ObservePropagatedFrame(mode_, frame.seconds);

    v1::FrameSegmentation message;
    message.set_sequence_id(record.sequence_id);
    message.set_index(record.index);
    v1::LabelMap* labels = message.mutable_labels();
    labels->set_width(frame.labels.cols);
    labels->set_height(frame.labels.rows);
    labels->set_png(std::move(upload.png));
    message.set_confidence(upload.confidence);
    message.set_frames_done(frame.position + 1);
    message.set_frames_total(frames_.size());
    message.set_model(model_);
    message.set_seconds(frame.seconds);
    message.set_keyframe(frame.keyframe);
    if (frame.disagreement.has_value()) {
      message.set_disagreement(*frame.disagreement);
    }
    message.set_ontology(ontology_);
    message.set_job_id(context_.job().id);
    return context_.Emit(message.SerializeAsString());
  }

 private:
  store::Store& store_;
  ServerMetrics& metrics_;
  JobContext& context_;
  const StoredFrames& frames_;
  const std::string model_;
  const std::string ontology_;
  const char* const mode_;
};

}  // namespace

absl::Status RunPropagationJob(store::Store& store, const ServedModels& models,
                               ServerMetrics& metrics, JobContext& context) {
  v1::PropagateRequest request;
  if (!request.ParseFromString(context.job().request)) {
    return absl::InvalidArgumentError(
        absl::StrCat("job ", context.job().id, ": the request does not parse"));
  }
  const std::string& id = request.sequence_id();
  TRANSEG_ASSIGN_OR_RETURN(
      std::vector<store::FrameRecord> records,
      store.ListFrames(id, 0, std::numeric_limits<int64_t>::max()));

  // The model: NOT_FOUND (listing the models) for an unknown name.
  // Results name the model with its version ("name@version").
  const bool builtin = ServedModels::IsBuiltin(request.model());
  std::string model = ServedModels::kBuiltin;
  std::unique_ptr<features::FeatureExtractor> vit;
  if (!builtin) {
    TRANSEG_ASSIGN_OR_RETURN(const ServedVit* found,
                             models.FindVit(request.model()));
    model = found->label;
    TRANSEG_ASSIGN_OR_RETURN(
        vit,
        features::VitFeatureExtractor::FromBorrowedModel(found->model.get()));
  }
  const features::FeatureExtractor& extractor =
      builtin ? static_cast<const features::FeatureExtractor&>(models.builtin())
              : *vit;
  TRANSEG_ASSIGN_OR_RETURN(const propagation::PropagateSequenceOptions options,
                           ToOptions(request, extractor));

  TRANSEG_ASSIGN_OR_RETURN(
      StoredKeyframes keyframes,
      ResolveKeyframes(store, id, records,
                       std::vector<int64_t>(request.keyframes().begin(),
                                            request.keyframes().end())));
  const StoredFrames frames(&store, std::move(records));
  PredictionSink sink(store, metrics, context, frames, model,
                      keyframes.ontology_name,
                      propagation::PropagationModeName(options.mode));
  return propagation::PropagateSequence(frames, std::move(keyframes.labels),
                                        *keyframes.ontology, extractor, options,
                                        sink)
      .status();
}

}  // namespace transeg::server
