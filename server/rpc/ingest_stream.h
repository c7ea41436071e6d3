// File: server/rpc/ingest_stream.h
//
// IngestReactor: the client-streaming side of the calls that store what the
// client sends (UploadSequence, SubmitMasks). One message is read at a time
// and made durable (Ingest) before the next is read, so the client is
// pushed back at the speed of durable storage and nothing is held beyond
// one message. The first message Ingest refuses ends the call with its
// status, its message followed by what stays stored ("(3 frames stored
// earlier in this stream are kept)"); the client's half-close ends it with
// Summarize's status. Runs on gRPC's threads, like the store calls it makes.
#ifndef TRANSEG_SERVER_RPC_INGEST_STREAM_H_
#define TRANSEG_SERVER_RPC_INGEST_STREAM_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "proto/grpc_status.h"

namespace transeg::server {

template <typename Request>
class IngestReactor : public grpc::ServerReadReactor<Request> {
 public:
  IngestReactor(const IngestReactor&) = delete;
  IngestReactor& operator=(const IngestReactor&) = delete;

  void OnReadDone(bool ok) final {
    if (!ok) {  // The client closed its side (or the call broke).
      this->Finish(ToGrpcStatus(Summarize()));
      return;
    }
    const absl::Status stored = Ingest(&message_);
    if (!stored.ok()) {
      this->Finish(ToGrpcStatus(absl::Status(
          stored.code(),
          absl::StrCat(stored.message(), " (", Kept(), " are kept)"))));
      return;
    }
    message_.Clear();
    this->StartRead(&message_);
  }
  void OnDone() final { delete this; }

 protected:
  IngestReactor() = default;
  ~IngestReactor() override = default;

  // Starts reading. Call it once, last in the derived class's constructor.
  void StartReading() { this->StartRead(&message_); }

  // Stores `message` (the derived class may take its bytes) and returns once
  // it is durable; an error ends the call.
  virtual absl::Status Ingest(Request* message) = 0;
  // What was stored before a refused message: "3 frames stored earlier in
  // this stream".
  virtual std::string Kept() const = 0;
  // The call's status once every message read is stored. Default: OK.
  virtual absl::Status Summarize() { return absl::OkStatus(); }

 private:
  Request message_;
};

}  // namespace transeg::server

#endif  // TRANSEG_SERVER_RPC_INGEST_STREAM_H_
