#include "server/rpc/submit_masks_reactor.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/ontology.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "proto/grpc_status.h"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

SubmitMasksReactor::SubmitMasksReactor(store::Store* store,
                                       ServerMetrics* metrics,
                                       v1::MaskReceipt* receipt)
    : store_(store), metrics_(metrics), receipt_(receipt) {
  StartRead(&mask_);
}

void SubmitMasksReactor::OnReadDone(bool ok) {
  if (!ok) {  // The client closed its side: every mask read is durable.
    Finish(grpc::Status::OK);
    return;
  }
  store::MaskKind kind = store::MaskKind::kAnnotation;
  absl::StatusOr<store::MaskOutcome> outcome = Ingest(&kind);
  if (!outcome.ok()) {
    Finish(ToGrpcStatus(absl::Status(
        outcome.status().code(),
        absl::StrCat(outcome.status().message(), " (",
                     receipt_->masks_stored() + receipt_->masks_unchanged(),
                     " masks received earlier in this stream are kept)"))));
    return;
  }
  if (*outcome == store::MaskOutcome::kUnchanged) {
    receipt_->set_masks_unchanged(receipt_->masks_unchanged() + 1);
  } else {
    receipt_->set_masks_stored(receipt_->masks_stored() + 1);
    metrics_->AddStoredMask(store::MaskKindName(kind));
  }
  mask_.Clear();
  StartRead(&mask_);
}

absl::StatusOr<store::MaskOutcome> SubmitMasksReactor::Ingest(
    store::MaskKind* kind) {
  const std::string name =
      absl::StrCat("mask of frame ", mask_.sequence_id(), "/", mask_.index());
  // Clients name ontologies; they never make the server open a file.
  const data::Ontology* ontology =
      data::Ontology::FindBuiltin(mask_.ontology());
  if (ontology == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": unknown ontology '", mask_.ontology(),
                     "' (known: rellis, rellis-train, rugd, davis)"));
  }
  absl::StatusOr<cv::Mat> ids = ToLabelIds(mask_.labels(), *ontology);
  if (!ids.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": ", ids.status().message()));
  }
  store::MaskUpload upload;
  upload.sequence_id = mask_.sequence_id();
  upload.index = mask_.index();
  switch (mask_.kind()) {
    case v1::MASK_KIND_UNSPECIFIED:
    case v1::MASK_KIND_ANNOTATION:
      upload.kind = store::MaskKind::kAnnotation;
      break;
    case v1::MASK_KIND_GROUND_TRUTH:
      upload.kind = store::MaskKind::kGroundTruth;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": unknown mask kind ", mask_.kind()));
  }
  // PNG masks are kept byte for byte; RLE ones are stored as grey id PNGs.
  if (mask_.labels().has_png()) {
    upload.png = mask_.labels().png();
  } else {
    std::vector<uchar> encoded;
    if (!cv::imencode(".png", *ids, encoded)) {
      return absl::InternalError(absl::StrCat(name, ": PNG encoding failed"));
    }
    upload.png.assign(encoded.begin(), encoded.end());
  }
  upload.ontology = mask_.ontology();
  upload.author = mask_.annotator();
  *kind = upload.kind;
  return store_->PutMask(upload);
}

}  // namespace transeg::server
