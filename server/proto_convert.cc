#include "server/proto_convert.h"

#include <utility>

namespace transeg::server {

store::FrameUpload ToFrameUpload(v1::Frame* frame) {
  store::FrameUpload upload;
  upload.sequence_id = frame->sequence_id();
  upload.index = frame->index();
  upload.capture_time_ns = frame->capture_time_ns();
  upload.camera_id = frame->camera_id();
  upload.robot_id = frame->robot_id();
  upload.encoded = std::move(*frame->mutable_image());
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
}

void ToProto(const store::FrameRecord& record, v1::Frame* out) {
  out->set_sequence_id(record.sequence_id);
  out->set_index(record.index);
  out->set_capture_time_ns(record.capture_time_ns);
  out->set_camera_id(record.camera_id);
  out->set_robot_id(record.robot_id);
  out->set_sha256(record.sha256);
}

}  // namespace transeg::server
