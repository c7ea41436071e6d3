// File: server/rpc/stored_stream.h
//
// StoredStreamReactor: the server-streaming side of the calls that send
// stored records as they are (GetFrames, GetSegmentation), on gRPC's
// threads: no worker, nothing computed. Each record's message, with its
// bytes read from the store, is built only when the previous write is done,
// so one message is in memory at a time and the client's flow control paces
// the reads. The call ends OK after the last record; CANCELLED when the
// client cancels or goes away; with Fill's status when a record cannot be
// read. Compare server/rpc/worker_stream.h, for responses computed on a
// worker thread.
#ifndef TRANSEG_SERVER_RPC_STORED_STREAM_H_
#define TRANSEG_SERVER_RPC_STORED_STREAM_H_

#include <cstddef>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "proto/grpc_status.h"

namespace transeg::server {

template <typename Response, typename Record>
class StoredStreamReactor : public grpc::ServerWriteReactor<Response> {
 public:
  StoredStreamReactor(const StoredStreamReactor&) = delete;
  StoredStreamReactor& operator=(const StoredStreamReactor&) = delete;

  void OnWriteDone(bool ok) final {
    if (!ok) {  // The client went away.
      this->Finish(ToGrpcStatus(absl::CancelledError("the client went away")));
      return;
    }
    WriteNext();
  }
  void OnDone() final { delete this; }

 protected:
  // `context` is the call's; it outlives the reactor.
  explicit StoredStreamReactor(grpc::CallbackServerContext* context)
      : context_(context) {}
  ~StoredStreamReactor() override = default;

  // Streams `records` in their order, or ends the call with their error.
  // Call it once, last in the derived class's constructor.
  void Start(absl::StatusOr<std::vector<Record>> records) {
    if (!records.ok()) {
      this->Finish(ToGrpcStatus(records.status()));
      return;
    }
    records_ = *std::move(records);
    WriteNext();
  }

  // The message of `record`, the position-th (0-based) of `total`, into the
  // cleared `out`; reads the record's bytes. An error ends the call with it.
  virtual absl::Status Fill(const Record& record, size_t position, size_t total,
                            Response* out) = 0;

 private:
  // Writes records_[next_] or finishes the call.
  void WriteNext() {
    if (context_->IsCancelled()) {
      this->Finish(
          ToGrpcStatus(absl::CancelledError("the client cancelled the call")));
      return;
    }
    if (next_ == records_.size()) {
      this->Finish(grpc::Status::OK);
      return;
    }
    const size_t position = next_++;
    message_.Clear();
    absl::Status filled =
        Fill(records_[position], position, records_.size(), &message_);
    if (!filled.ok()) {
      this->Finish(ToGrpcStatus(filled));
      return;
    }
    this->StartWrite(&message_);
  }

  grpc::CallbackServerContext* const context_;
  std::vector<Record> records_;
  size_t next_ = 0;
  // The message being written.
  Response message_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_STORED_STREAM_H_
