// File: server/rpc/refused_call.h
//
// RefusedCall is the reactor of a streaming call refused before any work
// started (server/ops/call_limit.h: the server is at its cap): it finishes the
// call with `status` at once and deletes itself when gRPC is done with it.
#ifndef TRANSEG_SERVER_RPC_REFUSED_CALL_H_
#define TRANSEG_SERVER_RPC_REFUSED_CALL_H_

#include "absl/status/status.h"
#include "proto/grpc_status.h"

namespace transeg::server {

// `Reactor`: a grpc::ServerWriteReactor<T>, ServerReadReactor<T> or
// ServerBidiReactor<T, U>.
template <typename Reactor>
class RefusedCall final : public Reactor {
 public:
  explicit RefusedCall(const absl::Status& status) {
    this->Finish(ToGrpcStatus(status));
  }
  void OnDone() override { delete this; }
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_REFUSED_CALL_H_
