#include "server/rpc/segmentation_service.h"

#include <bit>
#include <chrono>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/io/image.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "core/vit/attention_maps.h"
#include "core/vit/features_export.h"
#include "opencv2/imgproc.hpp"
#include "proto/grpc_status.h"
#include "server/jobs/stored_scoring.h"
#include "server/rpc/get_segmentation_reactor.h"
#include "server/rpc/job_stream_reactor.h"
#include "server/rpc/propagation_job.h"
#include "server/rpc/proto_convert.h"
#include "server/rpc/refused_call.h"

namespace transeg::server {
namespace {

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
  } else if (request.attention() || request.attention_maps()) {
    return absl::InvalidArgumentError(
        absl::StrCat(request.attention() ? "attention" : "attention_maps",
                     " needs a ViT model; the builtin extractor has none"));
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
    // The figures come from the same forward pass as the tensors.
    vit::AttentionMapsOptions maps;
    vit::FeaturesOptions& features = maps.features;
    features.attention = request.attention() || request.attention_maps();
    features.resize_height = height;  // 0 x 0 without a resize
    features.resize_width = width;
    TRANSEG_ASSIGN_OR_RETURN(
        vit::VitOutput result,
        vit->Forward(bgr, vit::FeaturesForwardOptions(features)));
    metrics_->ObserveInference(name, SecondsSince(start));
    out->set_grid_height(result.grid_h);
    out->set_grid_width(result.grid_w);
    SetTensor({result.patch_tokens.rows(), result.patch_tokens.cols()},
              result.patch_tokens.data(), out->mutable_patch_tokens());
    SetTensor({result.cls_token.size()}, result.cls_token.data(),
              out->mutable_cls_token());
    if (result.register_tokens.rows() > 0) {
      SetTensor({result.register_tokens.rows(), result.register_tokens.cols()},
                result.register_tokens.data(), out->mutable_register_tokens());
    }
    if (request.attention()) {
      const vit::AttentionMaps& a = *result.attention;
      SetTensor({a.num_heads, a.num_tokens, a.num_tokens}, a.values.data(),
                out->mutable_attention());
    }
    if (request.attention_maps()) {
      TRANSEG_ASSIGN_OR_RETURN(
          vit::AttentionFigures rendered,
          vit::RenderAttentionFigures(result, vit->config(), bgr, maps));
      for (vit::AttentionFigure& figure : rendered.figures) {
        v1::AttentionMap* map = out->add_attention_maps();
        map->set_name(std::move(figure.name));
        map->set_head(figure.head);
        map->set_heatmap_png(std::move(figure.heatmap_png));
        map->set_mask_png(std::move(figure.mask_png));
      }
    }
  }
  // gRPC would refuse the send with a bare RESOURCE_EXHAUSTED; say why.
  if (static_cast<int64_t>(out->ByteSizeLong()) > max_response_bytes_) {
    const int64_t bytes = static_cast<int64_t>(out->ByteSizeLong());
    int64_t figure_bytes = 0;
    for (const v1::AttentionMap& map : out->attention_maps()) {
      figure_bytes += static_cast<int64_t>(map.ByteSizeLong());
    }
    out->Clear();
    // The figures are drawn at the image's size, which a resize leaves.
    const bool figures_exceed = bytes - figure_bytes <= max_response_bytes_;
    return absl::ResourceExhaustedError(absl::StrCat(
        "the features are ", bytes, " bytes, over the server's ",
        max_response_bytes_, "-byte message limit; ",
        figures_exceed
            ? absl::StrCat("the attention maps (", figure_bytes,
                           " bytes of them) are drawn at the image's own "
                           "size: send a smaller image or ask for none")
            : "ask for a smaller resize or no attention"));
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
  response->set_replica(jobs_.runner->options().replica_id);
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerUnaryReactor* SegmentationService::ReloadModels(
    grpc::CallbackServerContext* context,
    const v1::ReloadModelsRequest* /*request*/, v1::ModelList* response) {
  const absl::Status reloaded = models_->Reload();
  DescribeModels(*models_, response);
  response->set_replica(jobs_.runner->options().replica_id);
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

absl::Status SegmentationService::ScoreImpl(const v1::ScoreRequest& request,
                                            v1::ScoreReport* out) const {
  TRANSEG_ASSIGN_OR_RETURN(const ScoreOptions options, ToScoreOptions(request));
  TRANSEG_ASSIGN_OR_RETURN(
      const ScoreResult result,
      request.source_case() == v1::ScoreRequest::kSequenceId
          ? ScoreStoredSequence(*store_, request.sequence_id(), options)
          : ScorePairs(WireLabelPairs(request.pairs()), options));
  ToProto(result, out);
  return absl::OkStatus();
}

grpc::ServerUnaryReactor* SegmentationService::Score(
    grpc::CallbackServerContext* context, const v1::ScoreRequest* request,
    v1::ScoreReport* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(ScoreImpl(*request, response)));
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
  // Results sent ahead of the client: at most two wait, the one being
  // written included.
  ServerMetrics* metrics = metrics_;
  return new JobStreamReactor<v1::PropagateRequest, v1::FrameSegmentation>(
      *std::move(slot), jobs_, kPropagateJobKind, *request, nullptr,
      {.capacity = 2, .on_depth = [metrics](int delta) {
         metrics->AddQueueDepth("propagate", delta);
       }});
}

grpc::ServerWriteReactor<v1::FrameSegmentation>*
SegmentationService::GetSegmentation(
    grpc::CallbackServerContext* context,
    const v1::GetSegmentationRequest* request) {
  return new GetSegmentationReactor(store_, context, *request);
}

}  // namespace transeg::server
