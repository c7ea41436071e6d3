// File: server/rpc/upload_sequence_reactor.h
//
// The reactor of one UploadSequence call. It reads one frame at a time and
// stores it durably before reading the next, so the client is pushed back at
// the speed of durable storage and nothing is held in memory beyond one
// frame. On the first bad frame the call ends with that frame's status; the
// frames stored before it stay stored.
#ifndef TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_
#define TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_

#include <set>
#include <string>

#include "core/store/store.h"
#include "server/ops/telemetry.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class UploadSequenceReactor final : public grpc::ServerReadReactor<v1::Frame> {
 public:
  // Starts reading. Deletes itself when the call is done.
  UploadSequenceReactor(store::Store* store, ServerMetrics* metrics,
                        v1::UploadSummary* summary);

  void OnReadDone(bool ok) override;
  void OnDone() override { delete this; }

 private:
  // Fills the summary's sequences and finishes the call with `status`.
  void FinishWith(absl::Status status);

  store::Store* const store_;
  ServerMetrics* const metrics_;
  v1::UploadSummary* const summary_;
  v1::Frame frame_;
  std::set<std::string> touched_sequences_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_
