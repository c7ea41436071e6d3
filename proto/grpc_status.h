// File: proto/grpc_status.h
//
// The one place where absl::Status and grpc::Status meet. Abseil's canonical
// codes are the gRPC codes, so the mapping is value-preserving both ways.
#ifndef TRANSEG_PROTO_GRPC_STATUS_H_
#define TRANSEG_PROTO_GRPC_STATUS_H_

#include "absl/status/status.h"
#include "grpcpp/support/status.h"

namespace transeg::server {

grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace transeg::server

#endif  // TRANSEG_PROTO_GRPC_STATUS_H_
