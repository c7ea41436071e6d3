// File: server/rpc/upload_sequence_reactor.h
//
// The reactor of one UploadSequence call. It reads one frame at a time and
// stores it durably before reading the next, so the client is pushed back at
// the speed of durable storage and nothing is held in memory beyond one
// frame (server/rpc/ingest_stream.h). On the first bad frame the call ends
// with that frame's status; the frames stored before it stay stored. The
// summary, sent when the client half-closes, counts only durable frames.
#ifndef TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_
#define TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_

#include <set>
#include <string>

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/ops/telemetry.h"
#include "server/rpc/ingest_stream.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class UploadSequenceReactor final : public IngestReactor<v1::Frame> {
 public:
  // Starts reading. Deletes itself when the call is done. `store` and
  // `metrics` are not owned.
  UploadSequenceReactor(store::Store* store, ServerMetrics* metrics,
                        v1::UploadSummary* summary);

 private:
  // Stores `frame` (taking its bytes), counting it in the summary.
  absl::Status Ingest(v1::Frame* frame) override;
  std::string Kept() const override;
  // Fills the summary's sequences.
  absl::Status Summarize() override;

  store::Store* const store_;
  ServerMetrics* const metrics_;
  v1::UploadSummary* const summary_;
  std::set<std::string> touched_sequences_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_UPLOAD_SEQUENCE_REACTOR_H_
