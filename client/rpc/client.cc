#include "client/rpc/client.h"

#include <type_traits>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/create_channel.h"
#include "grpcpp/grpcpp.h"
#include "proto/grpc_status.h"

namespace transeg::client {

using server::FromGrpcStatus;

std::unique_ptr<Client> Client::Connect(const std::string& target,
                                        const ClientOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_receive_bytes);
  args.SetMaxSendMessageSize(options.max_receive_bytes);
  if (!options.tls_server_name.empty()) {
    args.SetSslTargetNameOverride(options.tls_server_name);
  }
  return std::unique_ptr<Client>(new Client(
      grpc::CreateCustomChannel(target,
                                options.credentials != nullptr
                                    ? options.credentials
                                    : grpc::InsecureChannelCredentials(),
                                args),
      options));
}

Client::Client(std::shared_ptr<grpc::Channel> channel,
               const ClientOptions& options)
    : options_(options),
      channel_(std::move(channel)),
      labelling_(v1::LabellingService::NewStub(channel_)) {}

std::unique_ptr<grpc::ClientContext> Client::UnaryContext() const {
  auto context = std::make_unique<grpc::ClientContext>();
  context->set_deadline(
      absl::ToChronoTime(absl::Now() + options_.unary_timeout));
  return context;
}

absl::StatusOr<v1::SequenceInfo> Client::GetSequence(
    const std::string& sequence_id) {
  v1::GetSequenceRequest request;
  request.set_sequence_id(sequence_id);
  v1::SequenceInfo info;
  auto context = UnaryContext();
  grpc::Status status = labelling_->GetSequence(context.get(), request, &info);
  if (!status.ok()) return FromGrpcStatus(status);
  return info;
}

absl::StatusOr<std::vector<v1::SequenceInfo>> Client::ListSequences() {
  v1::ListSequencesResponse response;
  auto context = UnaryContext();
  grpc::Status status = labelling_->ListSequences(
      context.get(), v1::ListSequencesRequest(), &response);
  if (!status.ok()) return FromGrpcStatus(status);
  return std::vector<v1::SequenceInfo>(response.sequences().begin(),
                                       response.sequences().end());
}

std::unique_ptr<Client::UploadStream> Client::StartUpload() {
  std::unique_ptr<UploadStream> stream(new UploadStream());
  stream->context_.set_deadline(
      absl::ToChronoTime(absl::Now() + options_.stream_timeout));
  stream->writer_ =
      labelling_->UploadSequence(&stream->context_, &stream->summary_);
  return stream;
}

bool Client::UploadStream::Write(const v1::Frame& frame) {
  return writer_->Write(frame);
}

absl::StatusOr<v1::UploadSummary> Client::UploadStream::Finish() {
  writer_->WritesDone();
  grpc::Status status = writer_->Finish();
  if (!status.ok()) return FromGrpcStatus(status);
  return summary_;
}

absl::Status Client::GetFrames(
    const v1::GetFramesRequest& request,
    const std::function<bool(v1::Frame&)>& on_frame) {
  grpc::ClientContext context;
  context.set_deadline(
      absl::ToChronoTime(absl::Now() + options_.stream_timeout));
  std::unique_ptr<grpc::ClientReader<v1::Frame>> reader =
      labelling_->GetFrames(&context, request);
  v1::Frame frame;
  while (reader->Read(&frame)) {
    if (!on_frame(frame)) {
      context.TryCancel();
      break;
    }
  }
  return FromGrpcStatus(reader->Finish());
}

template <typename Request, typename Result>
absl::Status Client::FollowingJob(
    const Request& request,
    const std::function<std::unique_ptr<grpc::ClientReader<Result>>(
        grpc::ClientContext*, const Request&)>& open,
    const std::function<bool(Result&)>& on_result) {
  Request current = request;
  std::string job_id;
  int64_t received = 0;
  for (int reconnects = 0;; ++reconnects) {
    grpc::ClientContext context;
    context.set_deadline(
        absl::ToChronoTime(absl::Now() + options_.stream_timeout));
    std::unique_ptr<grpc::ClientReader<Result>> reader =
        open(&context, current);
    Result result;
    bool stopped = false;
    while (reader->Read(&result)) {
      if (job_id.empty()) job_id = result.job_id();
      ++received;
      if (!on_result(result)) {
        context.TryCancel();
        stopped = true;
        break;
      }
    }
    const absl::Status status = FromGrpcStatus(reader->Finish());
    // Only a replica that went away is worth another try; the job's own
    // errors and cancellations are the answer.
    if (stopped || status.code() != absl::StatusCode::kUnavailable ||
        job_id.empty() || reconnects >= options_.job_reconnects) {
      return status;
    }
    if (!channel_->WaitForConnected(
            absl::ToChronoTime(absl::Now() + options_.job_reconnect_wait))) {
      return status;
    }
    current = Request();
    current.set_follow_job(job_id);
    current.set_follow_from(received);
    if constexpr (std::is_same_v<Request, v1::SelectRequest>) {
      current.set_include_images(request.include_images());
    }
  }
}

absl::Status Client::SelectFrames(
    const v1::SelectRequest& request,
    const std::function<bool(v1::Pick&)>& on_pick) {
  return FollowingJob<v1::SelectRequest, v1::Pick>(
      request,
      [this](grpc::ClientContext* context, const v1::SelectRequest& r) {
        return labelling_->SelectFrames(context, r);
      },
      on_pick);
}

absl::StatusOr<v1::AnnotationStatus> Client::GetAnnotationStatus(
    const std::string& sequence_id) {
  v1::AnnotationStatusRequest request;
  request.set_sequence_id(sequence_id);
  v1::AnnotationStatus status;
  auto context = UnaryContext();
  grpc::Status s =
      labelling_->GetAnnotationStatus(context.get(), request, &status);
  if (!s.ok()) return FromGrpcStatus(s);
  return status;
}

std::unique_ptr<Client::MaskStream> Client::StartSubmitMasks() {
  std::unique_ptr<MaskStream> stream(new MaskStream());
  stream->context_.set_deadline(
      absl::ToChronoTime(absl::Now() + options_.stream_timeout));
  stream->writer_ =
      labelling_->SubmitMasks(&stream->context_, &stream->receipt_);
  return stream;
}

bool Client::MaskStream::Write(const v1::Mask& mask) {
  return writer_->Write(mask);
}

absl::StatusOr<v1::MaskReceipt> Client::MaskStream::Finish() {
  writer_->WritesDone();
  grpc::Status status = writer_->Finish();
  if (!status.ok()) return FromGrpcStatus(status);
  return receipt_;
}

namespace {

// Reads a FrameSegmentation stream to its end, or cancels it when
// `on_result` returns false.
absl::Status ReadSegmentations(
    grpc::ClientContext& context,
    grpc::ClientReader<v1::FrameSegmentation>& reader,
    const std::function<bool(v1::FrameSegmentation&)>& on_result) {
  v1::FrameSegmentation result;
  while (reader.Read(&result)) {
    if (!on_result(result)) {
      context.TryCancel();
      break;
    }
  }
  return FromGrpcStatus(reader.Finish());
}

}  // namespace

absl::Status Client::Propagate(
    const v1::PropagateRequest& request,
    const std::function<bool(v1::FrameSegmentation&)>& on_result) {
  auto stub = v1::SegmentationService::NewStub(channel_);
  return FollowingJob<v1::PropagateRequest, v1::FrameSegmentation>(
      request,
      [&stub](grpc::ClientContext* context, const v1::PropagateRequest& r) {
        return stub->Propagate(context, r);
      },
      on_result);
}

absl::Status Client::GetSegmentation(
    const v1::GetSegmentationRequest& request,
    const std::function<bool(v1::FrameSegmentation&)>& on_result) {
  grpc::ClientContext context;
  context.set_deadline(
      absl::ToChronoTime(absl::Now() + options_.stream_timeout));
  auto stub = v1::SegmentationService::NewStub(channel_);
  auto reader = stub->GetSegmentation(&context, request);
  return ReadSegmentations(context, *reader, on_result);
}

absl::StatusOr<v1::ScoreReport> Client::Score(const v1::ScoreRequest& request) {
  v1::ScoreReport report;
  auto context = UnaryContext();
  auto stub = v1::SegmentationService::NewStub(channel_);
  grpc::Status status = stub->Score(context.get(), request, &report);
  if (!status.ok()) return FromGrpcStatus(status);
  return report;
}

absl::StatusOr<v1::ExtractFeaturesResponse> Client::ExtractFeatures(
    const v1::ExtractFeaturesRequest& request) {
  v1::ExtractFeaturesResponse response;
  auto context = UnaryContext();
  auto stub = v1::SegmentationService::NewStub(channel_);
  grpc::Status status =
      stub->ExtractFeatures(context.get(), request, &response);
  if (!status.ok()) return FromGrpcStatus(status);
  return response;
}

absl::StatusOr<v1::ModelList> Client::ListModels() {
  v1::ModelList list;
  auto context = UnaryContext();
  auto stub = v1::SegmentationService::NewStub(channel_);
  grpc::Status status =
      stub->ListModels(context.get(), v1::ListModelsRequest(), &list);
  if (!status.ok()) return FromGrpcStatus(status);
  return list;
}

absl::StatusOr<v1::ModelList> Client::ReloadModels() {
  v1::ModelList list;
  auto context = UnaryContext();
  auto stub = v1::SegmentationService::NewStub(channel_);
  grpc::Status status =
      stub->ReloadModels(context.get(), v1::ReloadModelsRequest(), &list);
  if (!status.ok()) return FromGrpcStatus(status);
  return list;
}

std::unique_ptr<Client::LiveStream> Client::StartLive() {
  std::unique_ptr<LiveStream> live(new LiveStream());
  live->context_.set_deadline(
      absl::ToChronoTime(absl::Now() + options_.stream_timeout));
  live->stub_ = v1::SegmentationService::NewStub(channel_);
  live->stream_ = live->stub_->SegmentLive(&live->context_);
  return live;
}

bool Client::LiveStream::Write(const v1::LiveFrame& frame) {
  return stream_->Write(frame);
}

void Client::LiveStream::WritesDone() { stream_->WritesDone(); }

bool Client::LiveStream::Read(v1::FrameSegmentation* result) {
  return stream_->Read(result);
}

void Client::LiveStream::Cancel() { context_.TryCancel(); }

absl::Status Client::LiveStream::Finish() {
  return FromGrpcStatus(stream_->Finish());
}

absl::StatusOr<bool> Client::IsServing(const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  auto context = UnaryContext();
  grpc::Status status = stub->Check(context.get(), request, &response);
  if (!status.ok()) return FromGrpcStatus(status);
  return response.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

}  // namespace transeg::client
