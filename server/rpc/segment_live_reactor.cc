#include "server/rpc/segment_live_reactor.h"

#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/ontology.h"
#include "core/features/feature_extractor.h"
#include "core/features/vit_feature_extractor.h"
#include "core/io/image.h"
#include "core/propagation/label_propagator.h"
#include "core/propagation/sequence_propagation.h"
#include "core/util/elapsed.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"

namespace transeg::server {
namespace {

using Clock = std::chrono::steady_clock;

// `status` with `what` in front of its message, same code.
absl::Status Prefixed(const std::string& what, const absl::Status& status) {
  return absl::Status(status.code(),
                      absl::StrCat(what, ": ", std::string(status.message())));
}

std::string SizeText(cv::Size size) {
  return absl::StrCat(size.width, "x", size.height);
}

}  // namespace

struct SegmentLiveReactor::Session {
  // Fixed by the first message.
  std::string reference_id;
  std::string model;
  std::string sequence_id;
  // The built-in ontology of the reference masks, echoed in every reply.
  std::string ontology;
  // The snapshot the session's extractor comes from, and the label of the
  // version it serves ("builtin", "name", "name@version").
  std::shared_ptr<const ServedModels> models;
  std::string label;
  // The snapshot's builtin extractor, or vit_extractor.
  const features::FeatureExtractor* extractor = nullptr;
  std::unique_ptr<features::VitFeatureExtractor> vit_extractor;
  // The reference frames' size, which every live frame must have.
  cv::Size frame_size;
  std::unique_ptr<propagation::LabelPropagator> propagator;
  // Index of the latest frame segmented.
  int64_t last_index = -1;
};

SegmentLiveReactor::SegmentLiveReactor(CallLimit::Slot slot,
                                       const store::Store* store,
                                       const ModelCatalog* models,
                                       ServerMetrics* metrics,
                                       const SegmentLiveOptions& options)
    // queue_frames results wait to be sent besides the one being written.
    : WorkerStreamReactor(
          std::move(slot),
          {.capacity = static_cast<size_t>(options.queue_frames) + 1}),
      store_(store),
      models_(models),
      metrics_(metrics),
      options_(options) {
  {
    absl::MutexLock lock(&mu_);
    read_in_flight_ = true;
  }
  StartRead(&incoming_);
  StartWorker();  // Last: the worker reads every member above.
}

SegmentLiveReactor::~SegmentLiveReactor() = default;

bool SegmentLiveReactor::ClaimReadLocked() {
  // The read about to start will hold one frame more: start it only while
  // the bound leaves room for it, so held_ never exceeds queue_frames.
  if (read_in_flight_ || reads_over_ || broken_ || ending_ ||
      held_ >= options_.queue_frames) {
    return false;
  }
  read_in_flight_ = true;
  read_starting_ = true;
  return true;
}

void SegmentLiveReactor::StartClaimedRead() {
  StartRead(&incoming_);
  absl::MutexLock lock(&mu_);
  read_starting_ = false;
}

void SegmentLiveReactor::OnReadDone(bool ok) {
  bool read = false;
  {
    absl::MutexLock lock(&mu_);
    read_in_flight_ = false;
    if (!ok) {  // Half-close by the client, or the call broke.
      reads_over_ = true;
    } else if (ending_) {
      incoming_.Clear();  // Read after a failure: never segmented.
    } else {
      received_.push_back({std::move(incoming_), Clock::now()});
      incoming_.Clear();
      ++held_;
      metrics_->AddQueueDepth("live", 1);
      read = ClaimReadLocked();
    }
  }
  if (read) StartClaimedRead();
}

void SegmentLiveReactor::OnCancelled() {
  absl::MutexLock lock(&mu_);
  broken_ = true;
}

absl::Status SegmentLiveReactor::Produce() {
  const absl::Status status = SegmentFrames();
  EndReads();
  // The results before the end go out first (WorkerStreamReactor), then
  // the call ends with `status`.
  return status;
}

absl::Status SegmentLiveReactor::SegmentFrames() {
  for (;;) {
    // Room for the frame's result first: a slow reader stops the worker,
    // which stops the reads. Only the worker sends, so the room stays.
    TRANSEG_RETURN_IF_ERROR(WaitForRoom());
    Received frame;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return broken_ || !received_.empty() || reads_over_;
      };
      mu_.Await(absl::Condition(&ready));
      if (broken_) return absl::CancelledError("the client cancelled the call");
      if (received_.empty()) return absl::OkStatus();  // Half-closed.
      frame = std::move(received_.front());
      received_.pop_front();
    }
    absl::StatusOr<v1::FrameSegmentation> reply = Segment(frame.message);
    bool read = false;
    {
      absl::MutexLock lock(&mu_);
      if (reply.ok()) reply->set_frames_queued(held_);
      --held_;
      metrics_->AddQueueDepth("live", -1);
      if (!reply.ok()) return reply.status();
      read = ClaimReadLocked();
    }
    if (read) StartClaimedRead();
    TRANSEG_RETURN_IF_ERROR(
        Send(*std::move(reply), [this, read_at = frame.read_at] {
          // The latency a robot sees, less the network: read to send.
          metrics_->ObserveLiveFrame(SecondsSince(read_at));
        }));
  }
}

void SegmentLiveReactor::EndReads() {
  absl::MutexLock lock(&mu_);
  // Frames read after a failure are never segmented.
  ending_ = true;
  metrics_->AddQueueDepth("live", -held_);
  held_ = 0;
  received_.clear();
  // A read in flight is ended by Finish (OnReadDone(false)); one being
  // started must have started before Finish.
  mu_.Await(absl::Condition(
      +[](bool* starting) { return !*starting; }, &read_starting_));
}

absl::Status SegmentLiveReactor::OpenSession(const v1::LiveFrame& first) {
  auto session = std::make_unique<Session>();
  session->reference_id = first.reference_sequence_id();
  session->sequence_id = first.frame().sequence_id();
  if (session->reference_id.empty()) {
    return absl::InvalidArgumentError(
        "the first message must name reference_sequence_id, the stored "
        "sequence whose annotated frames are the context");
  }
  const std::string reference =
      absl::StrCat("reference sequence \"", session->reference_id, "\"");
  // The model first: an unknown name costs no reference loading.
  const bool builtin = ServedModels::IsBuiltin(first.model());
  session->model = builtin ? ServedModels::kBuiltin : first.model();
  session->models = models_->Current();
  session->label = ServedModels::kBuiltin;
  if (builtin) {
    session->extractor = &session->models->builtin();
  } else {
    TRANSEG_ASSIGN_OR_RETURN(const ServedVit* served,
                             session->models->FindVit(session->model));
    session->label = served->label;
    const vit::VitModel* vit = served->model.get();
    // DINO's video-segmentation normalisation, as Propagate's.
    features::VitFeatureOptions vit_options;
    vit_options.num_threads = options_.propagation.num_threads;
    TRANSEG_ASSIGN_OR_RETURN(
        session->vit_extractor,
        features::VitFeatureExtractor::FromBorrowedModel(vit, vit_options));
    session->extractor = session->vit_extractor.get();
  }

  absl::StatusOr<store::SequenceInfo> info =
      store_->GetSequence(session->reference_id);
  if (!info.ok()) return Prefixed(reference, info.status());
  session->frame_size = cv::Size(info->width, info->height);
  absl::StatusOr<std::vector<store::MaskRecord>> masks =
      store_->ListMasks(session->reference_id, store::MaskKind::kAnnotation);
  if (!masks.ok()) return Prefixed(reference, masks.status());
  if (masks->empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        reference,
        " has no annotation masks; submit some (SubmitMasks) first"));
  }
  const std::string& ontology_name = masks->front().ontology;
  const data::Ontology* ontology = data::Ontology::FindBuiltin(ontology_name);
  if (ontology == nullptr) {  // SubmitMasks accepts built-in names only.
    return absl::InternalError(
        absl::StrCat(reference, ": stored mask of frame ", masks->front().index,
                     " has unknown ontology '", ontology_name, "'"));
  }
  session->ontology = ontology_name;
  std::vector<bool> is_void(256, false);
  for (int id = 0; id < 256; ++id) is_void[id] = ontology->IsIgnored(id);

  // The references in index order (ListMasks' order), each its mask read as
  // SubmitMasks checked it and its frame's features.
  std::vector<features::FeatureMap> features;
  std::vector<cv::Mat> labels;
  std::vector<bool> present(256, false);
  for (const store::MaskRecord& mask : *masks) {
    const std::string key = absl::StrCat(reference, " keyframe ", mask.index);
    if (mask.ontology != ontology_name) {
      return absl::FailedPreconditionError(absl::StrCat(
          reference, " mixes ontologies: the mask of frame ",
          masks->front().index, " is '", ontology_name, "', that of frame ",
          mask.index, " '", mask.ontology, "'"));
    }
    absl::StatusOr<std::string> png = store_->ReadMask(
        session->reference_id, mask.index, store::MaskKind::kAnnotation);
    if (!png.ok()) return Prefixed(key, png.status());
    absl::StatusOr<cv::Mat> ids = data::DecodeLabelMap(*png, *ontology);
    if (!ids.ok()) return Prefixed(key, ids.status());
    absl::StatusOr<std::string> encoded =
        store_->ReadFrame(session->reference_id, mask.index);
    if (!encoded.ok()) return Prefixed(key, encoded.status());
    absl::StatusOr<cv::Mat> bgr = io::DecodeImage(*encoded);
    if (!bgr.ok()) return Prefixed(key, bgr.status());
    absl::StatusOr<features::FeatureMap> map = propagation::DavisFeatures(
        *session->extractor, *bgr, options_.short_side);
    if (!map.ok()) return Prefixed(key, map.status());
    const cv::Mat grid = propagation::ResizeLabelsNearest(
        *ids, cv::Size(map->grid_w, map->grid_h));
    for (int id : propagation::PresentClassIds(grid, is_void)) {
      present[id] = true;
    }
    features.push_back(*std::move(map));
    labels.push_back(*std::move(ids));
  }
  std::vector<int> class_ids;
  for (int id = 0; id < 256; ++id) {
    if (present[id]) class_ids.push_back(id);
  }
  if (class_ids.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat(reference,
                     ": its masks hold no non-void class at the feature "
                     "resolution, so there is nothing to propagate"));
  }
  TRANSEG_ASSIGN_OR_RETURN(
      session->propagator,
      propagation::LabelPropagator::Create(options_.propagation, class_ids));
  absl::Status set = session->propagator->SetReferences(features, labels);
  if (!set.ok()) return Prefixed(reference, set);
  session_ = std::move(session);
  return absl::OkStatus();
}

absl::Status SegmentLiveReactor::CheckFixedFields(
    const v1::LiveFrame& message) const {
  const v1::Frame& frame = message.frame();
  if (!message.reference_sequence_id().empty() &&
      message.reference_sequence_id() != session_->reference_id) {
    return absl::InvalidArgumentError(absl::StrCat(
        "reference_sequence_id \"", message.reference_sequence_id(),
        "\" differs from the stream's \"", session_->reference_id,
        "\" (leave it empty after the first message)"));
  }
  if (!message.model().empty() && (ServedModels::IsBuiltin(message.model())
                                       ? ServedModels::kBuiltin
                                       : message.model()) != session_->model) {
    return absl::InvalidArgumentError(absl::StrCat(
        "model \"", message.model(), "\" differs from the stream's \"",
        session_->model, "\" (leave it empty after the first message)"));
  }
  if (frame.sequence_id() != session_->sequence_id) {
    return absl::InvalidArgumentError(absl::StrCat(
        "sequence_id \"", frame.sequence_id(),
        "\" differs from the stream's \"", session_->sequence_id, "\""));
  }
  if (frame.index() <= session_->last_index) {
    return absl::InvalidArgumentError(
        absl::StrCat("index ", frame.index(), " follows index ",
                     session_->last_index, "; indices must increase"));
  }
  return absl::OkStatus();
}

absl::Status SegmentLiveReactor::FollowModelSwap(const v1::LiveFrame& message) {
  if (ServedModels::IsBuiltin(session_->model)) return absl::OkStatus();
  const std::shared_ptr<const ServedModels> current = models_->Current();
  if (current == session_->models) return absl::OkStatus();
  absl::StatusOr<const ServedVit*> served = current->FindVit(session_->model);
  // A model that disappeared keeps serving the stream on its old version.
  if (!served.ok() || (*served)->label == session_->label) {
    return absl::OkStatus();
  }
  v1::LiveFrame first = message;
  first.set_reference_sequence_id(session_->reference_id);
  first.set_model(session_->model);
  const int64_t last_index = session_->last_index;
  TRANSEG_RETURN_IF_ERROR(OpenSession(first));
  session_->last_index = last_index;
  return absl::OkStatus();
}

absl::StatusOr<v1::FrameSegmentation> SegmentLiveReactor::Segment(
    const v1::LiveFrame& message) {
  const auto start = Clock::now();
  if (!message.has_frame()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "message ", frames_done_, " of the stream carries no frame"));
  }
  const v1::Frame& frame = message.frame();
  const std::string name =
      absl::StrCat("live frame ", frame.sequence_id(), "/", frame.index());
  if (frame.index() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": the index must be >= 0"));
  }
  if (session_ == nullptr) {
    absl::Status opened = OpenSession(message);
    if (!opened.ok()) return Prefixed(name, opened);
  } else {
    absl::Status fixed = CheckFixedFields(message);
    if (!fixed.ok()) return Prefixed(name, fixed);
    absl::Status followed = FollowModelSwap(message);
    if (!followed.ok()) return Prefixed(name, followed);
  }
  absl::StatusOr<cv::Mat> bgr =
      io::DecodeImage(frame.image(), options_.max_frame_pixels);
  if (!bgr.ok()) return Prefixed(name, bgr.status());
  if (bgr->size() != session_->frame_size) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ": the frame is ", SizeText(bgr->size()),
        " but the stream's frames (those of reference sequence \"",
        session_->reference_id, "\") are ", SizeText(session_->frame_size)));
  }
  absl::StatusOr<features::FeatureMap> map = propagation::DavisFeatures(
      *session_->extractor, *bgr, options_.short_side);
  if (!map.ok()) return Prefixed(name, map.status());
  metrics_->ObserveInference(session_->model, SecondsSince(start));
  absl::StatusOr<propagation::PropagatedFrame> result =
      session_->propagator->Push(*map, bgr->size());
  if (!result.ok()) return Prefixed(name, result.status());
  session_->last_index = frame.index();

  v1::FrameSegmentation reply;
  reply.set_sequence_id(frame.sequence_id());
  reply.set_index(frame.index());
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", result->labels, png)) {
      return absl::InternalError(absl::StrCat(name, ": PNG encoding failed"));
    }
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat(name, ": PNG encoding failed: ", e.what()));
  }
  reply.mutable_labels()->set_width(result->labels.cols);
  reply.mutable_labels()->set_height(result->labels.rows);
  reply.mutable_labels()->set_png(png.data(), png.size());
  reply.set_confidence(result->confidence);
  reply.set_frames_done(++frames_done_);
  reply.set_model(session_->label);
  reply.set_ontology(session_->ontology);
  reply.set_seconds(SecondsSince(start));
  return reply;
}

}  // namespace transeg::server
