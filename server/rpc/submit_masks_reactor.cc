// File: server/rpc/submit_masks_reactor.cc
#include "server/rpc/submit_masks_reactor.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "core/data/ontology.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "server/rpc/proto_convert.h"

namespace transeg::server {

SubmitMasksReactor::SubmitMasksReactor(store::Store* store,
                                       ServerMetrics* metrics,
                                       v1::MaskReceipt* receipt)
    : store_(store), metrics_(metrics), receipt_(receipt) {
  StartReading();
}

std::string SubmitMasksReactor::Kept() const {
  return absl::StrCat(receipt_->masks_stored() + receipt_->masks_unchanged(),
                      " masks received earlier in this stream");
}

absl::Status SubmitMasksReactor::Ingest(v1::Mask* mask) {
  const std::string name =
      absl::StrCat("mask of frame ", mask->sequence_id(), "/", mask->index());
  // Clients name ontologies; they never make the server open a file.
  const data::Ontology* ontology =
      data::Ontology::FindBuiltin(mask->ontology());
  if (ontology == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": unknown ontology '", mask->ontology(),
                     "' (known: rellis, rellis-train, rugd, davis)"));
  }
  absl::StatusOr<cv::Mat> ids = ToLabelIds(mask->labels(), *ontology);
  if (!ids.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": ", ids.status().message()));
  }
  store::MaskUpload upload;
  upload.sequence_id = mask->sequence_id();
  upload.index = mask->index();
  switch (mask->kind()) {
    case v1::MASK_KIND_UNSPECIFIED:
    case v1::MASK_KIND_ANNOTATION:
      upload.kind = store::MaskKind::kAnnotation;
      break;
    case v1::MASK_KIND_GROUND_TRUTH:
      upload.kind = store::MaskKind::kGroundTruth;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": unknown mask kind ", mask->kind()));
  }
  // PNG masks are kept byte for byte; RLE ones are stored as grey id PNGs.
  if (mask->labels().has_png()) {
    upload.png = mask->labels().png();
  } else {
    std::vector<uchar> encoded;
    if (!cv::imencode(".png", *ids, encoded)) {
      return absl::InternalError(absl::StrCat(name, ": PNG encoding failed"));
    }
    upload.png.assign(encoded.begin(), encoded.end());
  }
  upload.ontology = mask->ontology();
  upload.author = mask->annotator();
  TRANSEG_ASSIGN_OR_RETURN(const store::MaskOutcome outcome,
                           store_->PutMask(upload));
  if (outcome == store::MaskOutcome::kUnchanged) {
    receipt_->set_masks_unchanged(receipt_->masks_unchanged() + 1);
  } else {
    receipt_->set_masks_stored(receipt_->masks_stored() + 1);
    metrics_->AddStoredMask(store::MaskKindName(upload.kind));
  }
  return absl::OkStatus();
}

}  // namespace transeg::server
