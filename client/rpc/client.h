// File: client/rpc/client.h
//
// A typed wrapper over the transeg stubs: every call sets a deadline and
// returns absl::Status / StatusOr with the server's code and message.
#ifndef TRANSEG_CLIENT_RPC_CLIENT_H_
#define TRANSEG_CLIENT_RPC_CLIENT_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "grpcpp/channel.h"
#include "grpcpp/security/credentials.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::client {

struct ClientOptions {
  // Deadline of unary calls.
  absl::Duration unary_timeout = absl::Seconds(30);
  // Deadline of streaming calls (uploads of long sequences take a while).
  absl::Duration stream_timeout = absl::Hours(12);
  // Largest message accepted from the server, bytes (one frame). Default 64
  // MiB.
  int max_receive_bytes = 64 << 20;
  // Channel credentials (TLS, tokens: client/commands/connection.h builds
  // them); null: plaintext.
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  // With TLS: the name the server certificate must carry, when it differs
  // from the target's host. Empty: the target's host.
  std::string tls_server_name;
  // Propagate and SelectFrames are jobs (docs/jobs.md): when their stream
  // breaks UNAVAILABLE after the first result (the replica went away), the
  // call follows the same job again, from the next result, on whichever
  // replica the channel connects to within job_reconnect_wait, up to
  // job_reconnects times. A server that stays away (one machine, no
  // replicas) costs one wait. 0: no reconnection.
  int job_reconnects = 5;
  absl::Duration job_reconnect_wait = absl::Seconds(2);
};

class Client {
 public:
  // Connects (lazily) to `target`, "host:port" or "unix:/path".
  static std::unique_ptr<Client> Connect(const std::string& target,
                                         const ClientOptions& options = {});

  // Errors: the server's (NOT_FOUND for an unknown sequence), or UNAVAILABLE
  // when it cannot be reached.
  absl::StatusOr<v1::SequenceInfo> GetSequence(const std::string& sequence_id);
  absl::StatusOr<std::vector<v1::SequenceInfo>> ListSequences();

  // One open UploadSequence stream. Write frames, then Finish.
  class UploadStream {
   public:
    // Sends one frame; false when the stream broke (Finish tells why).
    bool Write(const v1::Frame& frame);
    // Closes the stream; the server's summary or its error.
    absl::StatusOr<v1::UploadSummary> Finish();

   private:
    friend class Client;
    UploadStream() = default;
    grpc::ClientContext context_;
    v1::UploadSummary summary_;
    std::unique_ptr<grpc::ClientWriter<v1::Frame>> writer_;
  };
  std::unique_ptr<UploadStream> StartUpload();

  // Streams frames, calling `on_frame` for each; stops early (CANCELLED) when
  // it returns false.
  absl::Status GetFrames(const v1::GetFramesRequest& request,
                         const std::function<bool(v1::Frame&)>& on_frame);

  // Runs SelectFrames, calling `on_pick` for each pick in pick order; stops
  // early (the server stops the work, CANCELLED) when it returns false.
  // A stream broken by a replica going away is resumed (job_reconnects):
  // `on_pick` still sees each pick once, in order.
  // Errors: the server's (docs/api.md, SelectFrames).
  absl::Status SelectFrames(const v1::SelectRequest& request,
                            const std::function<bool(v1::Pick&)>& on_pick);
  // Errors: NOT_FOUND for an unknown sequence, UNAVAILABLE.
  absl::StatusOr<v1::AnnotationStatus> GetAnnotationStatus(
      const std::string& sequence_id);

  // One open SubmitMasks stream. Write masks, then Finish.
  class MaskStream {
   public:
    // Sends one mask; false when the stream broke (Finish tells why).
    bool Write(const v1::Mask& mask);
    // Closes the stream; the server's receipt or its error (which names
    // the offending frame).
    absl::StatusOr<v1::MaskReceipt> Finish();

   private:
    friend class Client;
    MaskStream() = default;
    grpc::ClientContext context_;
    v1::MaskReceipt receipt_;
    std::unique_ptr<grpc::ClientWriter<v1::Mask>> writer_;
  };
  std::unique_ptr<MaskStream> StartSubmitMasks();

  // Runs Propagate, calling `on_result` for each frame's result in index
  // order; stops early (the server stops the work, CANCELLED) when it
  // returns false. Resumed as SelectFrames is. Errors: the server's
  // (docs/api.md, Propagate).
  absl::Status Propagate(
      const v1::PropagateRequest& request,
      const std::function<bool(v1::FrameSegmentation&)>& on_result);
  // The stored results of the latest Propagate, as Propagate does.
  absl::Status GetSegmentation(
      const v1::GetSegmentationRequest& request,
      const std::function<bool(v1::FrameSegmentation&)>& on_result);
  // Score (pairs or a stored sequence). Errors: the server's.
  absl::StatusOr<v1::ScoreReport> Score(const v1::ScoreRequest& request);

  // ExtractFeatures of one image. Errors: the server's.
  absl::StatusOr<v1::ExtractFeaturesResponse> ExtractFeatures(
      const v1::ExtractFeaturesRequest& request);

  // The server's models and versions (ListModels), or after a hot reload
  // (ReloadModels, admin). Errors: the server's; a reload that refused a
  // version is FAILED_PRECONDITION naming it.
  absl::StatusOr<v1::ModelList> ListModels();
  absl::StatusOr<v1::ModelList> ReloadModels();

  // One open SegmentLive stream. Write may run on one thread while Read
  // runs on another; each of them from one thread at a time.
  class LiveStream {
   public:
    // Sends one frame; blocks while the server's queue is full
    // (back-pressure); false when the stream broke (Finish tells why).
    bool Write(const v1::LiveFrame& frame);
    // No more frames: the server finishes the queued ones, then the call.
    void WritesDone();
    // The next result, in the order the frames were sent; false at the end.
    bool Read(v1::FrameSegmentation* result);
    // Stops the call (the server stops segmenting); Finish says CANCELLED.
    void Cancel();
    // After Read returned false: OK, or the server's error.
    absl::Status Finish();

   private:
    friend class Client;
    LiveStream() = default;
    grpc::ClientContext context_;
    std::unique_ptr<v1::SegmentationService::Stub> stub_;
    std::unique_ptr<
        grpc::ClientReaderWriter<v1::LiveFrame, v1::FrameSegmentation>>
        stream_;
  };
  std::unique_ptr<LiveStream> StartLive();

  // Health of `service` ("" = the whole server): SERVING or not.
  absl::StatusOr<bool> IsServing(const std::string& service);

  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  Client(std::shared_ptr<grpc::Channel> channel, const ClientOptions& options);
  std::unique_ptr<grpc::ClientContext> UnaryContext() const;

  // Runs the job call `open` makes for `request` (Propagate, SelectFrames),
  // delivering each result to `on_result`; resumes a broken stream with
  // follow_job / follow_from (ClientOptions::job_reconnects).
  template <typename Request, typename Result>
  absl::Status FollowingJob(
      const Request& request,
      const std::function<std::unique_ptr<grpc::ClientReader<Result>>(
          grpc::ClientContext*, const Request&)>& open,
      const std::function<bool(Result&)>& on_result);

  const ClientOptions options_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::LabellingService::Stub> labelling_;
};

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_RPC_CLIENT_H_
