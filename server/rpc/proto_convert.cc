#include "server/rpc/proto_convert.h"

#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/status_macros.h"

namespace transeg::server {

store::FrameUpload ToFrameUpload(v1::Frame* frame) {
  store::FrameUpload upload;
  upload.sequence_id = frame->sequence_id();
  upload.index = frame->index();
  upload.capture_time_ns = frame->capture_time_ns();
  upload.camera_id = frame->camera_id();
  upload.robot_id = frame->robot_id();
  upload.encoded = std::move(*frame->mutable_image());
  // Presence, not value, says whether the frame carries intrinsics; the
  // store checks the values.
  if (frame->has_intrinsics()) {
    const v1::CameraIntrinsics& k = frame->intrinsics();
    upload.intrinsics = store::CameraIntrinsics{k.fx(), k.fy(), k.cx(), k.cy()};
  }
  return upload;
}

void ToProto(const store::SequenceInfo& info, v1::SequenceInfo* out) {
  out->set_sequence_id(info.id);
  out->set_frame_count(info.frame_count);
  out->set_width(info.width);
  out->set_height(info.height);
  out->clear_stored_ranges();
  for (const store::IndexRange& range : info.stored_ranges) {
    v1::IndexRange* r = out->add_stored_ranges();
    r->set_begin(range.begin);
    r->set_end(range.end);
  }
  out->set_total_bytes(info.total_bytes);
  out->set_created_time_ns(info.created_time_ns);
  out->set_updated_time_ns(info.updated_time_ns);
  if (info.intrinsics) {
    v1::CameraIntrinsics* k = out->mutable_intrinsics();
    k->set_fx(info.intrinsics->fx);
    k->set_fy(info.intrinsics->fy);
    k->set_cx(info.intrinsics->cx);
    k->set_cy(info.intrinsics->cy);
  } else {
    out->clear_intrinsics();
  }
}

void ToProto(const store::FrameRecord& record, v1::Frame* out) {
  out->set_sequence_id(record.sequence_id);
  out->set_index(record.index);
  out->set_capture_time_ns(record.capture_time_ns);
  out->set_camera_id(record.camera_id);
  out->set_robot_id(record.robot_id);
  out->set_sha256(record.sha256);
}

namespace {

// Expands alternating (id, length) runs, checking them first so that nothing
// is allocated for a map whose runs do not cover it exactly.
absl::StatusOr<cv::Mat> DecodeRunLength(const v1::LabelMap& labels,
                                        const data::Ontology& ontology) {
  const v1::RunLengthLabels& rle = labels.rle();
  if (rle.ids_size() != rle.lengths_size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("rle has ", rle.ids_size(), " ids but ",
                     rle.lengths_size(), " lengths"));
  }
  int64_t total = 0;
  for (int run = 0; run < rle.ids_size(); ++run) {
    const uint32_t id = rle.ids(run);
    if (id > 255) {
      return absl::InvalidArgumentError(
          absl::StrCat("rle run ", run, " has id ", id, " (ids are 0-255)"));
    }
    if (ontology.Find(static_cast<int>(id)) == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("rle run ", run, ": id ", id,
                       " is no class of ontology '", ontology.name(), "'"));
    }
    total += rle.lengths(run);
  }
  const int64_t pixels = int64_t{labels.width()} * labels.height();
  if (total != pixels) {
    return absl::InvalidArgumentError(
        absl::StrCat("rle runs sum to ", total, " pixels but the map is ",
                     labels.width(), "x", labels.height(), " = ", pixels));
  }
  cv::Mat ids(labels.height(), labels.width(), CV_8UC1);
  uint8_t* out = ids.ptr<uint8_t>(0);  // continuous: freshly allocated
  for (int run = 0; run < rle.ids_size(); ++run) {
    std::memset(out, static_cast<int>(rle.ids(run)), rle.lengths(run));
    out += rle.lengths(run);
  }
  return ids;
}

}  // namespace

absl::StatusOr<cv::Mat> ToLabelIds(const v1::LabelMap& labels,
                                   const data::Ontology& ontology) {
  const int64_t pixels = int64_t{labels.width()} * labels.height();
  if (labels.width() <= 0 || labels.height() <= 0 ||
      pixels > kMaxLabelMapPixels) {
    return absl::InvalidArgumentError(
        absl::StrCat("the map declares ", labels.width(), "x", labels.height(),
                     "; width and height must be positive, with at most ",
                     kMaxLabelMapPixels, " pixels"));
  }
  switch (labels.encoding_case()) {
    case v1::LabelMap::kPng: {
      TRANSEG_ASSIGN_OR_RETURN(cv::Mat ids,
                               data::DecodeLabelMap(labels.png(), ontology));
      if (ids.cols != labels.width() || ids.rows != labels.height()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "the png is ", ids.cols, "x", ids.rows, " but the map declares ",
            labels.width(), "x", labels.height()));
      }
      return ids;
    }
    case v1::LabelMap::kRle:
      return DecodeRunLength(labels, ontology);
    case v1::LabelMap::ENCODING_NOT_SET:
      break;
  }
  return absl::InvalidArgumentError("the map has no png or rle encoding");
}

absl::StatusOr<SelectionRequest> ToSelectionRequest(
    const v1::SelectRequest& request) {
  SelectionRequest out;
  out.sequence_ids.assign(request.sequence_ids().begin(),
                          request.sequence_ids().end());
  out.budget_per_sequence = request.budget_per_sequence();
  out.global_budget = request.global_budget();
  switch (request.strategy()) {
    case v1::SELECTION_STRATEGY_UNSPECIFIED:
    case v1::SELECTION_STRATEGY_PROPAGATION:
      out.strategy = SelectionRequest::Strategy::kPropagation;
      break;
    case v1::SELECTION_STRATEGY_DIVERSITY:
      out.strategy = SelectionRequest::Strategy::kDiversity;
      break;
    case v1::SELECTION_STRATEGY_DIVERSITY_UNCERTAINTY:
      out.strategy = SelectionRequest::Strategy::kDiversityUncertainty;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unknown strategy ", request.strategy()));
  }
  out.lambda = request.lambda();
  switch (request.descriptor_source()) {
    case v1::DESCRIPTOR_SOURCE_UNSPECIFIED:
    case v1::DESCRIPTOR_SOURCE_BUILTIN:
      out.descriptors = SelectionRequest::Descriptors::kBuiltin;
      break;
    case v1::DESCRIPTOR_SOURCE_DEPTH:
      out.descriptors = SelectionRequest::Descriptors::kDepth;
      break;
    case v1::DESCRIPTOR_SOURCE_VIT_CLS:
      out.descriptors = SelectionRequest::Descriptors::kVitCls;
      break;
    case v1::DESCRIPTOR_SOURCE_VIT_PATCH_MEAN:
      out.descriptors = SelectionRequest::Descriptors::kVitPatchMean;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "unknown descriptor_source ", request.descriptor_source()));
  }
  out.model = request.model();
  out.round = request.round();
  out.first_index = request.first_index();
  switch (request.student()) {
    case v1::STUDENT_UNSPECIFIED:
      break;
    case v1::STUDENT_LABEL_ENTROPY:
      out.student = SelectionRequest::Student::kLabelEntropy;
      break;
    case v1::STUDENT_DEPTH:
      out.student = SelectionRequest::Student::kDepth;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unknown student ", request.student()));
  }
  out.depth_model = request.depth_model();
  return out;
}

absl::StatusOr<ScoreOptions> ToScoreOptions(const v1::ScoreRequest& request) {
  ScoreOptions options;
  switch (request.metric()) {
    case v1::METRIC_UNSPECIFIED:
    case v1::METRIC_MIOU:
      options.metric = ScoreMetric::kMiou;
      break;
    case v1::METRIC_JF:
      options.metric = ScoreMetric::kJf;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unknown metric ", request.metric()));
  }
  options.ontology = request.ontology();
  return options;
}

absl::StatusOr<cv::Mat> WireLabelPairs::Decode(
    int i, Side side, const data::Ontology& ontology) const {
  const v1::LabelPair& pair = pairs_.pairs(i);
  return ToLabelIds(
      side == Side::kPrediction ? pair.prediction() : pair.ground_truth(),
      ontology);
}

namespace {

void ToProto(const eval::Statistics& stats, v1::MeasureStats* out) {
  out->set_mean(stats.mean);
  out->set_recall(stats.recall);
  out->set_decay(stats.decay);
}

}  // namespace

void ToProto(const ScoreResult& result, v1::ScoreReport* out) {
  switch (result.metric) {
    case ScoreMetric::kMiou:
      out->set_miou(result.miou);
      out->set_pixel_accuracy(result.pixel_accuracy);
      for (const ScoreResult::ClassRow& row : result.per_class) {
        v1::ClassScore* score = out->add_per_class();
        score->set_class_id(row.id);
        score->set_name(row.name);
        score->set_iou(row.iou);
        score->set_gt_pixels(row.gt_pixels);
      }
      break;
    case ScoreMetric::kJf:
      ToProto(result.davis.j, out->mutable_j());
      ToProto(result.davis.f, out->mutable_f());
      out->set_j_and_f(result.davis.j_and_f);
      break;
  }
  out->set_frames(result.frames);
}

}  // namespace transeg::server
