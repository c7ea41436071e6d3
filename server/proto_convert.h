// File: server/proto_convert.h
//
// Translation between wire messages (transeg.v1) and core types. Services
// call these and nothing else touches both worlds.
#ifndef TRANSEG_SERVER_PROTO_CONVERT_H_
#define TRANSEG_SERVER_PROTO_CONVERT_H_

#include "core/store/store.h"
#include "transeg/v1/common.pb.h"

namespace transeg::server {

// Moves the image bytes out of `frame` (it is left without them).
store::FrameUpload ToFrameUpload(v1::Frame* frame);

void ToProto(const store::SequenceInfo& info, v1::SequenceInfo* out);

// Fills every field but the image bytes.
void ToProto(const store::FrameRecord& record, v1::Frame* out);

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_PROTO_CONVERT_H_
