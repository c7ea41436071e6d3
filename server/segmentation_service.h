// File: server/segmentation_service.h
//
// transeg.v1.SegmentationService. Registered so that health, reflection and
// clients see it; Propagate, SegmentLive, ExtractFeatures and Score answer
// UNIMPLEMENTED (gRPC's default for methods not overridden) until the
// propagation, ViT and scoring issues wire them in.
#ifndef TRANSEG_SERVER_SEGMENTATION_SERVICE_H_
#define TRANSEG_SERVER_SEGMENTATION_SERVICE_H_

#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

class SegmentationService final
    : public v1::SegmentationService::CallbackService {};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_SEGMENTATION_SERVICE_H_
