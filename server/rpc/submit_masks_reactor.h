// File: server/rpc/submit_masks_reactor.h
//
// The reactor of one SubmitMasks call. Like uploads, it reads one mask at a
// time and makes it durable before reading the next; the first bad mask ends
// the call with its status, and the masks stored before it stay stored
// (server/rpc/ingest_stream.h). Each mask is checked against its frame
// (stored, same size) and against its ontology (a built-in name; every id a
// class of it). PNG masks are stored byte for byte, RLE masks as grey id
// PNGs.
#ifndef TRANSEG_SERVER_RPC_SUBMIT_MASKS_REACTOR_H_
#define TRANSEG_SERVER_RPC_SUBMIT_MASKS_REACTOR_H_

#include <string>

#include "absl/status/status.h"
#include "core/store/store.h"
#include "server/ops/telemetry.h"
#include "server/rpc/ingest_stream.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {

class SubmitMasksReactor final : public IngestReactor<v1::Mask> {
 public:
  // Starts reading. Deletes itself when the call is done. `store` and
  // `metrics` are not owned.
  SubmitMasksReactor(store::Store* store, ServerMetrics* metrics,
                     v1::MaskReceipt* receipt);

 private:
  // Validates `mask` and stores it, counting it in the receipt.
  absl::Status Ingest(v1::Mask* mask) override;
  std::string Kept() const override;

  store::Store* const store_;
  ServerMetrics* const metrics_;
  v1::MaskReceipt* const receipt_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_SUBMIT_MASKS_REACTOR_H_
