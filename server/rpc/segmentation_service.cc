#include "server/rpc/segmentation_service.h"

#include <bit>
#include <chrono>
#include <initializer_list>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/ontology.h"
#include "core/eval/confusion_matrix.h"
#include "core/eval/davis.h"
#include "core/io/image.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "opencv2/imgproc.hpp"
#include "proto/grpc_status.h"
#include "server/rpc/get_segmentation_reactor.h"
#include "server/rpc/propagate_reactor.h"
#include "server/rpc/proto_convert.h"
#include "server/rpc/refused_call.h"

namespace transeg::server {
namespace {

// Prefixes `status` with the pair it concerns: pair 3 ("00003") prediction.
absl::Status AtPair(const absl::Status& status, int index,
                    const v1::LabelPair& pair, const char* which) {
  return absl::Status(status.code(),
                      absl::StrCat("pair ", index, " (\"", pair.name(), "\")",
                                   which, ": ", std::string(status.message())));
}

struct DecodedPair {
  cv::Mat prediction;
  cv::Mat ground_truth;
};

absl::StatusOr<DecodedPair> DecodePair(const v1::LabelPairs& pairs, int index,
                                       const data::Ontology& ontology) {
  const v1::LabelPair& pair = pairs.pairs(index);
  DecodedPair decoded;
  absl::StatusOr<cv::Mat> prediction = ToLabelIds(pair.prediction(), ontology);
  if (!prediction.ok()) {
    return AtPair(prediction.status(), index, pair, " prediction");
  }
  absl::StatusOr<cv::Mat> ground_truth =
      ToLabelIds(pair.ground_truth(), ontology);
  if (!ground_truth.ok()) {
    return AtPair(ground_truth.status(), index, pair, " ground truth");
  }
  return DecodedPair{*std::move(prediction), *std::move(ground_truth)};
}

void ToProto(const eval::Statistics& stats, v1::MeasureStats* out) {
  out->set_mean(stats.mean);
  out->set_recall(stats.recall);
  out->set_decay(stats.decay);
}

// One confusion matrix over all pairs, as eval::ScoreSegmentation does for
// folders (predictions resized to the ground truth with nearest neighbour).
absl::Status ScoreMiou(const v1::LabelPairs& pairs,
                       const data::Ontology& ontology, v1::ScoreReport* out) {
  std::vector<int> ignore;
  for (const data::ClassInfo& c : ontology.classes()) {
    if (ontology.IsIgnored(c.id)) ignore.push_back(c.id);
  }
  eval::ConfusionMatrix matrix(ontology.max_id() + 1, ignore);
  for (int i = 0; i < pairs.pairs_size(); ++i) {
    TRANSEG_ASSIGN_OR_RETURN(DecodedPair pair, DecodePair(pairs, i, ontology));
    absl::Status added = matrix.Add(pair.ground_truth, pair.prediction);
    if (!added.ok()) return AtPair(added, i, pairs.pairs(i), "");
  }
  const eval::SegmentationScores scores = eval::ComputeScores(matrix);
  out->set_miou(scores.mean_iou);
  out->set_pixel_accuracy(scores.pixel_accuracy);
  for (const eval::ClassScore& c : scores.classes) {
    if (!c.present) continue;
    v1::ClassScore* score = out->add_per_class();
    score->set_class_id(c.id);
    const data::ClassInfo* info = ontology.Find(c.id);
    score->set_name(info != nullptr ? info->name : absl::StrCat("id_", c.id));
    score->set_iou(c.iou);
    score->set_gt_pixels(c.tp + c.fn);
  }
  out->set_frames(pairs.pairs_size());
  return absl::OkStatus();
}

// The pairs are one sequence in order, scored with the DAVIS semi-supervised
// protocol as eval::ScoreVideoObjects scores a folder: objects from the first
// ground truth, frames 1..N-2 evaluated. The first and last pairs are still
// decoded and checked, so a bad map never passes unnoticed.
absl::Status ScoreJf(const v1::LabelPairs& pairs,
                     const data::Ontology& ontology, v1::ScoreReport* out) {
  const int n = pairs.pairs_size();
  if (n < 3) {
    return absl::InvalidArgumentError(absl::StrCat(
        "J&F needs at least 3 pairs (the first and last are not scored), got ",
        n));
  }
  TRANSEG_ASSIGN_OR_RETURN(DecodedPair first, DecodePair(pairs, 0, ontology));
  absl::StatusOr<eval::SemiSupervisedSequence> sequence =
      eval::SemiSupervisedSequence::Create("pairs", first.ground_truth);
  if (!sequence.ok()) {
    return AtPair(sequence.status(), 0, pairs.pairs(0), " ground truth");
  }
  for (int i = 1; i + 1 < n; ++i) {
    TRANSEG_ASSIGN_OR_RETURN(DecodedPair pair, DecodePair(pairs, i, ontology));
    absl::Status added = sequence->AddFrame(pair.ground_truth, pair.prediction);
    if (!added.ok()) return AtPair(added, i, pairs.pairs(i), "");
  }
  TRANSEG_RETURN_IF_ERROR(DecodePair(pairs, n - 1, ontology).status());
  TRANSEG_ASSIGN_OR_RETURN(std::vector<eval::ObjectResult> objects,
                           sequence->Finish());
  const eval::DavisSummary summary = eval::Summarise(objects);
  ToProto(summary.j, out->mutable_j());
  ToProto(summary.f, out->mutable_f());
  out->set_j_and_f(summary.j_and_f);
  out->set_frames(n - 2);
  return absl::OkStatus();
}

// The pairs form of Score (ScoreStoredSequence turns a sequence into one).
absl::Status ScoreRequestPairs(const v1::ScoreRequest& request,
                               v1::ScoreReport* out) {
  if (request.pairs().pairs_size() == 0) {
    return absl::InvalidArgumentError("no pairs to score");
  }
  const bool jf = request.metric() == v1::METRIC_JF;
  if (!jf && request.metric() != v1::METRIC_MIOU &&
      request.metric() != v1::METRIC_UNSPECIFIED) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown metric ", request.metric()));
  }
  const std::string name = request.ontology().empty()
                               ? (jf ? "davis" : "rellis")
                               : request.ontology();
  // Clients name ontologies; they never make the server open a file.
  const data::Ontology* ontology = data::Ontology::FindBuiltin(name);
  if (ontology == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown ontology '", name,
                     "' (known: rellis, rellis-train, rugd, davis)"));
  }
  return jf ? ScoreJf(request.pairs(), *ontology, out)
            : ScoreMiou(request.pairs(), *ontology, out);
}

// Shape and little-endian float32 bytes of `values` (C order).
void SetTensor(std::initializer_list<int64_t> shape, const float* values,
               v1::Tensor* out) {
  static_assert(std::endian::native == std::endian::little,
                "Tensor.data is little-endian float32");
  int64_t count = 1;
  for (int64_t d : shape) {
    out->add_shape(d);
    count *= d;
  }
  out->set_data(reinterpret_cast<const char*>(values),
                static_cast<size_t>(count) * sizeof(float));
}

}  // namespace

absl::Status SegmentationService::Features(
    const v1::ExtractFeaturesRequest& request,
    v1::ExtractFeaturesResponse* out) const {
  const int height = request.resize_height(), width = request.resize_width();
  if (height < 0 || width < 0 || (height > 0) != (width > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("resize ", height, "x", width,
                     ": give both sides (positive) or neither"));
  }
  const bool resize = height > 0;
  // The snapshot this request works on; results name the version.
  const std::shared_ptr<const ServedModels> models = models_->Current();
  const bool builtin = ServedModels::IsBuiltin(request.model());
  std::string name = ServedModels::kBuiltin;
  const vit::VitModel* vit = nullptr;
  if (!builtin) {
    TRANSEG_ASSIGN_OR_RETURN(const ServedVit* served,
                             models->FindVit(request.model()));
    vit = served->model.get();
    name = served->label;
  } else if (request.attention()) {
    return absl::InvalidArgumentError(
        "attention needs a ViT model; the builtin extractor has none");
  }
  TRANSEG_ASSIGN_OR_RETURN(
      cv::Mat bgr, io::DecodeImage(request.image(), live_.max_frame_pixels));
  out->set_model(name);
  const auto start = std::chrono::steady_clock::now();
  if (builtin) {
    // The same bilinear resize as vit::ResizePolicy::kBilinear.
    cv::Mat input = bgr;
    if (resize) {
      cv::resize(bgr, input, cv::Size(width, height), 0, 0, cv::INTER_LINEAR);
    }
    TRANSEG_ASSIGN_OR_RETURN(features::FeatureMap map,
                             models->builtin().Extract(input));
    metrics_->ObserveInference(name, SecondsSince(start));
    out->set_grid_height(map.grid_h);
    out->set_grid_width(map.grid_w);
    SetTensor({map.patches.rows(), map.patches.cols()}, map.patches.data(),
              out->mutable_patch_tokens());
    SetTensor({map.global.size()}, map.global.data(), out->mutable_cls_token());
  } else {
    // As `transeg features` (vit::WriteFeatures): ImageNet normalisation.
    vit::ForwardOptions forward;
    forward.attention = request.attention();
    if (resize) {
      forward.preprocess.resize = vit::ResizePolicy::kBilinear;
      forward.preprocess.height = height;
      forward.preprocess.width = width;
    }
    TRANSEG_ASSIGN_OR_RETURN(vit::VitOutput result, vit->Forward(bgr, forward));
    metrics_->ObserveInference(name, SecondsSince(start));
    out->set_grid_height(result.grid_h);
    out->set_grid_width(result.grid_w);
    SetTensor({result.patch_tokens.rows(), result.patch_tokens.cols()},
              result.patch_tokens.data(), out->mutable_patch_tokens());
    SetTensor({result.cls_token.size()}, result.cls_token.data(),
              out->mutable_cls_token());
    if (result.attention) {
      const vit::AttentionMaps& a = *result.attention;
      SetTensor({a.num_heads, a.num_tokens, a.num_tokens}, a.values.data(),
                out->mutable_attention());
    }
  }
  // gRPC would refuse the send with a bare RESOURCE_EXHAUSTED; say why.
  if (static_cast<int64_t>(out->ByteSizeLong()) > max_response_bytes_) {
    const int64_t bytes = static_cast<int64_t>(out->ByteSizeLong());
    out->Clear();
    return absl::ResourceExhaustedError(absl::StrCat(
        "the features are ", bytes, " bytes, over the server's ",
        max_response_bytes_,
        "-byte message limit; ask for a smaller resize or no attention"));
  }
  return absl::OkStatus();
}

grpc::ServerUnaryReactor* SegmentationService::ExtractFeatures(
    grpc::CallbackServerContext* context,
    const v1::ExtractFeaturesRequest* request,
    v1::ExtractFeaturesResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(Features(*request, response)));
  return reactor;
}

namespace {

// The catalog's models as ListModels / ReloadModels report them.
void DescribeModels(const ModelCatalog& catalog, v1::ModelList* out) {
  const std::shared_ptr<const ServedModels> current = catalog.Current();
  out->set_loaded(catalog.loaded());
  v1::ModelInfo* builtin = out->add_models();
  builtin->set_name(ServedModels::kBuiltin);
  builtin->set_label(ServedModels::kBuiltin);
  builtin->set_kind(ServedModels::kBuiltin);
  for (const ModelState& state : catalog.States()) {
    v1::ModelInfo* info = out->add_models();
    info->set_name(state.name);
    info->set_kind(ModelKindName(state.kind));
    info->set_version(state.version);
    info->set_label(state.label);
    info->set_file(state.file.string());
    info->set_refused_version(state.refused_version);
    info->set_refused_reason(state.refused_reason);
    if (auto it = current->vits().find(state.name);
        it != current->vits().end()) {
      const vit::VitConfig& config = it->second.model->config();
      info->set_patch_size(config.patch_size);
      info->set_embed_dim(config.embed_dim);
      info->set_depth(config.depth);
    }
    if (auto it = current->sdes().find(state.name);
        it != current->sdes().end()) {
      const sde::DepthNetworkConfig& config = it->second.network->config();
      info->set_input_width(config.input_width);
      info->set_input_height(config.input_height);
    }
  }
}

}  // namespace

grpc::ServerUnaryReactor* SegmentationService::ListModels(
    grpc::CallbackServerContext* context,
    const v1::ListModelsRequest* /*request*/, v1::ModelList* response) {
  DescribeModels(*models_, response);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* SegmentationService::ReloadModels(
    grpc::CallbackServerContext* context,
    const v1::ReloadModelsRequest* /*request*/, v1::ModelList* response) {
  const absl::Status reloaded = models_->Reload();
  DescribeModels(*models_, response);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(reloaded));
  return reactor;
}

grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>*
SegmentationService::SegmentLive(grpc::CallbackServerContext* /*context*/) {
  absl::StatusOr<CallLimit::Slot> slot = live_streams_->Acquire();
  if (!slot.ok()) {
    return new RefusedCall<
        grpc::ServerBidiReactor<v1::LiveFrame, v1::FrameSegmentation>>(
        slot.status());
  }
  return new SegmentLiveReactor(*std::move(slot), store_, models_, metrics_,
                                live_);
}

absl::Status SegmentationService::ScoreStoredSequence(
    const v1::ScoreRequest& request, v1::ScoreReport* out) const {
  const std::string& id = request.sequence_id();
  TRANSEG_ASSIGN_OR_RETURN(const store::SequenceInfo info,
                           store_->GetSequence(id));
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<store::MaskRecord> predictions,
                           store_->ListMasks(id, store::MaskKind::kPrediction));
  TRANSEG_ASSIGN_OR_RETURN(
      const std::vector<store::MaskRecord> truths,
      store_->ListMasks(id, store::MaskKind::kGroundTruth));
  if (predictions.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "sequence ", id, " has no predictions: run Propagate first"));
  }
  if (truths.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", id,
                     " has no ground truth: submit masks of kind "
                     "MASK_KIND_GROUND_TRUTH first"));
  }
  std::map<int64_t, const store::MaskRecord*> truth_at;
  for (const store::MaskRecord& m : truths) truth_at[m.index] = &m;
  v1::ScoreRequest scored;
  scored.set_metric(request.metric());
  std::string ontology = request.ontology();
  const bool given = !ontology.empty();
  v1::LabelPairs* pairs = scored.mutable_pairs();
  for (const store::MaskRecord& prediction : predictions) {
    auto it = truth_at.find(prediction.index);
    if (it == truth_at.end()) continue;
    const store::MaskRecord& truth = *it->second;
    // Without a named ontology all masks must agree on theirs.
    for (const store::MaskRecord* m : {&prediction, &truth}) {
      if (given) break;
      if (ontology.empty()) ontology = m->ontology;
      if (m->ontology != ontology) {
        return absl::FailedPreconditionError(absl::StrCat(
            "sequence ", id, ": the masks name different ontologies (\"",
            ontology, "\", and \"", m->ontology, "\" at frame ", m->index, " ",
            store::MaskKindName(m->kind), "); name one in the request"));
      }
    }
    v1::LabelPair* pair = pairs->add_pairs();
    pair->set_name(absl::StrCat(prediction.index));
    for (auto [record, map] :
         {std::pair{&prediction, pair->mutable_prediction()},
          std::pair{&truth, pair->mutable_ground_truth()}}) {
      TRANSEG_ASSIGN_OR_RETURN(
          std::string png, store_->ReadMask(id, record->index, record->kind));
      map->set_width(info.width);
      map->set_height(info.height);
      map->set_png(std::move(png));
    }
  }
  if (pairs->pairs_size() == 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", id, ": no frame has both a prediction (",
                     predictions.size(), " frames) and ground truth (",
                     truths.size(), " frames)"));
  }
  scored.set_ontology(ontology);
  return ScoreRequestPairs(scored, out);
}

grpc::ServerUnaryReactor* SegmentationService::Score(
    grpc::CallbackServerContext* context, const v1::ScoreRequest* request,
    v1::ScoreReport* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(
      ToGrpcStatus(request->source_case() == v1::ScoreRequest::kSequenceId
                       ? ScoreStoredSequence(*request, response)
                       : ScoreRequestPairs(*request, response)));
  return reactor;
}

grpc::ServerWriteReactor<v1::FrameSegmentation>* SegmentationService::Propagate(
    grpc::CallbackServerContext* /*context*/,
    const v1::PropagateRequest* request) {
  absl::StatusOr<CallLimit::Slot> slot = batch_calls_->Acquire();
  if (!slot.ok()) {
    return new RefusedCall<grpc::ServerWriteReactor<v1::FrameSegmentation>>(
        slot.status());
  }
  return new PropagateReactor(*std::move(slot), store_, models_->Current(),
                              metrics_, *request);
}

grpc::ServerWriteReactor<v1::FrameSegmentation>*
SegmentationService::GetSegmentation(
    grpc::CallbackServerContext* context,
    const v1::GetSegmentationRequest* request) {
  return new GetSegmentationReactor(store_, context, *request);
}

}  // namespace transeg::server
