#include "server/jobs/stored_propagation.h"

#include <algorithm>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/io/image.h"
#include "core/util/status_macros.h"

namespace transeg::server {

absl::StatusOr<cv::Mat> StoredFrames::Read(int t) const {
  const store::FrameRecord& r = records_[t];
  TRANSEG_ASSIGN_OR_RETURN(std::string bytes,
                           store_->ReadFrame(r.sequence_id, r.index));
  absl::StatusOr<cv::Mat> bgr = io::DecodeImage(bytes);
  if (!bgr.ok()) {
    return absl::Status(bgr.status().code(),
                        absl::StrCat("frame ", Name(t), ": ",
                                     std::string(bgr.status().message())));
  }
  return bgr;
}

std::string StoredFrames::Name(int t) const {
  return store::FrameName(records_[t].sequence_id, records_[t].index);
}

absl::StatusOr<StoredKeyframes> ResolveKeyframes(
    const store::Store& store, const std::string& id,
    const std::vector<store::FrameRecord>& records,
    std::vector<int64_t> requested) {
  // Keyframes: the requested ones, or every annotated frame.
  TRANSEG_ASSIGN_OR_RETURN(const std::vector<store::MaskRecord> annotations,
                           store.ListMasks(id, store::MaskKind::kAnnotation));
  if (annotations.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("sequence ", id,
                     " has no annotation masks: submit masks (SubmitMasks, "
                     "kind annotation) before propagating"));
  }
  std::map<int64_t, int> position;
  for (size_t t = 0; t < records.size(); ++t) {
    position[records[t].index] = static_cast<int>(t);
  }
  std::map<int64_t, const store::MaskRecord*> annotated;
  for (const store::MaskRecord& m : annotations) annotated[m.index] = &m;
  std::vector<int64_t> keyframes = std::move(requested);
  if (keyframes.empty()) {
    for (const auto& [index, mask] : annotated) keyframes.push_back(index);
  }
  std::sort(keyframes.begin(), keyframes.end());
  keyframes.erase(std::unique(keyframes.begin(), keyframes.end()),
                  keyframes.end());
  for (int64_t k : keyframes) {
    if (!position.contains(k)) {
      return absl::OutOfRangeError(absl::StrCat(
          "keyframe ", store::FrameName(id, k), " is not a stored frame"));
    }
    if (!annotated.contains(k)) {
      return absl::FailedPreconditionError(
          absl::StrCat("keyframe ", store::FrameName(id, k),
                       " has no annotation mask: submit one first"));
    }
  }
  // One ontology for the whole run: the annotations'.
  const std::string ontology_name = annotated[keyframes.front()]->ontology;
  for (int64_t k : keyframes) {
    if (annotated[k]->ontology != ontology_name) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the annotations name different ontologies: ",
          store::FrameName(id, keyframes.front()), " \"", ontology_name, "\", ",
          store::FrameName(id, k), " \"", annotated[k]->ontology, "\""));
    }
  }
  StoredKeyframes resolved;
  resolved.ontology_name = ontology_name;
  resolved.ontology = data::Ontology::FindBuiltin(ontology_name);
  if (resolved.ontology == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the annotations name an unknown ontology \"", ontology_name, "\""));
  }
  for (int64_t k : keyframes) {
    propagation::KeyframeLabels key;
    key.position = position[k];
    key.name = absl::StrCat(store::FrameName(id, k), " (annotation)");
    TRANSEG_ASSIGN_OR_RETURN(
        const std::string png,
        store.ReadMask(id, k, store::MaskKind::kAnnotation));
    absl::StatusOr<cv::Mat> ids = data::DecodeLabelMap(png, *resolved.ontology);
    if (!ids.ok()) {
      return absl::Status(ids.status().code(),
                          absl::StrCat("mask ", key.name, ": ",
                                       std::string(ids.status().message())));
    }
    key.labels = *std::move(ids);
    resolved.labels.push_back(std::move(key));
  }
  return resolved;
}

}  // namespace transeg::server
