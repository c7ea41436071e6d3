#include "tests/server/server_fixture.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <numeric>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/io/file.h"
#include "grpcpp/grpcpp.h"

namespace transeg::server {

namespace fs = std::filesystem;

fs::path DavisFramePath(const fs::path& data, const std::string& name, int t) {
  return data / "davis2016/JPEGImages/480p" / name /
         absl::StrFormat("%05d.jpg", t);
}

fs::path DavisMaskPath(const fs::path& data, const std::string& name, int t) {
  return data / "davis2016/Annotations/480p" / name /
         absl::StrFormat("%05d.png", t);
}

fs::path BlackswanFramePath(const fs::path& data, int t) {
  return DavisFramePath(data, "blackswan", t);
}

fs::path BlackswanMaskPath(const fs::path& data, int t) {
  return DavisMaskPath(data, "blackswan", t);
}

namespace {

std::string ReadBytes(const fs::path& path) {
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(path);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *std::move(bytes) : std::string();
}

}  // namespace

std::vector<std::string> DavisFrames(const fs::path& data,
                                     const std::string& name, int count) {
  std::vector<std::string> frames;
  for (int t = 0; t < count; ++t) {
    frames.push_back(ReadBytes(DavisFramePath(data, name, t)));
  }
  return frames;
}

v1::Frame MakeFrame(const std::string& sequence, int64_t index,
                    std::string image) {
  v1::Frame frame;
  frame.set_sequence_id(sequence);
  frame.set_index(index);
  frame.set_image(std::move(image));
  return frame;
}

int ConnectLocal(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

std::string HttpExchange(int port, const std::string& request) {
  const int fd = ConnectLocal(port);
  if (fd < 0) return "";
  if (write(fd, request.data(), request.size()) < 0) {
    close(fd);
    return "";
  }
  std::string response;
  char buffer[4096];
  ssize_t n;
  while ((n = read(fd, buffer, sizeof(buffer))) > 0) response.append(buffer, n);
  close(fd);
  return response;
}

std::string HttpGet(int port, const std::string& path) {
  return HttpExchange(port, absl::StrCat("GET ", path, " HTTP/1.0\r\n\r\n"));
}

StandaloneServer ServeAlone(grpc::Service* service) {
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(),
                           &port);
  builder.RegisterService(service);
  StandaloneServer alone;
  alone.server = builder.BuildAndStart();
  if (alone.server != nullptr) {
    alone.channel = grpc::CreateChannel(absl::StrFormat("127.0.0.1:%d", port),
                                        grpc::InsecureChannelCredentials());
  }
  return alone;
}

void ServerFixture::StartServer(ServerOptions options, bool with_metrics) {
  labelling_.reset();
  segmentation_.reset();
  server_.reset();
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = with_metrics ? "127.0.0.1:0" : "";
  options.data_dir = dir_.path() / "store";
  absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  server_ = *std::move(server);
  auto channel = grpc::CreateChannel(server_->target(),
                                     grpc::InsecureChannelCredentials());
  labelling_ = v1::LabellingService::NewStub(channel);
  segmentation_ = v1::SegmentationService::NewStub(channel);
}

void ServerFixture::UploadFrames(const std::string& sequence,
                                 const std::vector<std::string>& images) {
  grpc::ClientContext context;
  v1::UploadSummary summary;
  auto writer = labelling_->UploadSequence(&context, &summary);
  for (size_t t = 0; t < images.size(); ++t) {
    v1::Frame frame;
    frame.set_sequence_id(sequence);
    frame.set_index(static_cast<int64_t>(t));
    frame.set_image(images[t]);
    ASSERT_TRUE(writer->Write(frame)) << "frame " << t;
  }
  writer->WritesDone();
  const grpc::Status status = writer->Finish();
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(summary.frames_stored() + summary.frames_already_present(),
            static_cast<int64_t>(images.size()));
}

void ServerFixture::UploadBlackswan(const fs::path& data,
                                    const std::string& sequence, int count) {
  UploadFrames(sequence, DavisFrames(data, "blackswan", count));
}

void ServerFixture::SubmitDavisMasks(const fs::path& data,
                                     const std::string& name,
                                     const std::string& sequence,
                                     const std::vector<int64_t>& indices,
                                     v1::MaskKind kind) {
  grpc::ClientContext context;
  v1::MaskReceipt receipt;
  auto writer = labelling_->SubmitMasks(&context, &receipt);
  for (int64_t t : indices) {
    v1::Mask mask;
    mask.set_sequence_id(sequence);
    mask.set_index(t);
    mask.set_ontology("davis");
    mask.set_annotator("test");
    mask.set_kind(kind);
    mask.mutable_labels()->set_width(854);
    mask.mutable_labels()->set_height(480);
    mask.mutable_labels()->set_png(
        ReadBytes(DavisMaskPath(data, name, static_cast<int>(t))));
    ASSERT_TRUE(writer->Write(mask)) << "mask " << t;
  }
  writer->WritesDone();
  const grpc::Status status = writer->Finish();
  ASSERT_TRUE(status.ok()) << status.error_message();
}

void ServerFixture::SubmitBlackswanMasks(const fs::path& data,
                                         const std::string& sequence,
                                         const std::vector<int64_t>& indices,
                                         v1::MaskKind kind) {
  SubmitDavisMasks(data, "blackswan", sequence, indices, kind);
}

std::vector<int64_t> ServerFixture::FirstFrames(int count) {
  std::vector<int64_t> indices(count);
  std::iota(indices.begin(), indices.end(), 0);
  return indices;
}

}  // namespace transeg::server
