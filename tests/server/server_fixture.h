// File: tests/server/server_fixture.h
//
// ServerFixture: the real transeg Server on 127.0.0.1:0 over a temporary
// store, with a stub for each service, and the uploads that the service
// tests share: frames as given, DAVIS frames (JPEG) and masks (DAVIS palette
// PNGs, 854 x 480). Used by tests/server/*_test.cc; every helper ASSERTs, so
// call it through ASSERT_NO_FATAL_FAILURE where the rest of the test depends
// on it.
#ifndef TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_
#define TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

// Frame `t` of DAVIS sequence `name` and its annotation under the sample
// data; the Blackswan ones for "blackswan".
std::filesystem::path DavisFramePath(const std::filesystem::path& data,
                                     const std::string& name, int t);
std::filesystem::path DavisMaskPath(const std::filesystem::path& data,
                                    const std::string& name, int t);
std::filesystem::path BlackswanFramePath(const std::filesystem::path& data,
                                         int t);
std::filesystem::path BlackswanMaskPath(const std::filesystem::path& data,
                                        int t);
// The bytes of DAVIS `name`'s frames 0..count-1.
std::vector<std::string> DavisFrames(const std::filesystem::path& data,
                                     const std::string& name, int count);

// A hand-built service (its own store, models or limits) alone on a gRPC
// server at 127.0.0.1:<free port>, and a channel to it; `server` is null
// when it could not start.
struct StandaloneServer {
  std::unique_ptr<grpc::Server> server;
  std::shared_ptr<grpc::Channel> channel;
};
StandaloneServer ServeAlone(grpc::Service* service);

// An upload message: frame `index` of `sequence` with its encoded bytes.
v1::Frame MakeFrame(const std::string& sequence, int64_t index,
                    std::string image);

// A TCP connection to 127.0.0.1:`port` (a file descriptor the caller
// closes), or -1 when nothing listens.
int ConnectLocal(int port);

// Sends `request` as it is on a new connection to 127.0.0.1:`port` and
// returns all the server answers until it closes; "" when nothing answers.
std::string HttpExchange(int port, const std::string& request);

// The answer to a plain HTTP/1.0 GET of `path` on 127.0.0.1:`port`,
// headers included; "" when nothing answers.
std::string HttpGet(int port, const std::string& path);

class ServerFixture : public ::testing::Test {
 protected:
  // (Re)starts the server over the fixture's store (dir_/store): `options`
  // with the listen address (127.0.0.1:0), the metrics address (127.0.0.1:0
  // with `with_metrics`, else none) and
  // data_dir replaced.
  void StartServer(ServerOptions options = {}, bool with_metrics = false);

  // Uploads `images` as frames 0..n-1 of `sequence` in one UploadSequence
  // call; each must be stored or already present.
  void UploadFrames(const std::string& sequence,
                    const std::vector<std::string>& images);
  // Blackswan's frames 0..count-1 as `sequence`.
  void UploadBlackswan(const std::filesystem::path& data,
                       const std::string& sequence, int count);
  // Submits DAVIS `name`'s masks of `indices` for `sequence` as `kind`, in
  // one SubmitMasks call.
  void SubmitDavisMasks(const std::filesystem::path& data,
                        const std::string& name, const std::string& sequence,
                        const std::vector<int64_t>& indices,
                        v1::MaskKind kind = v1::MASK_KIND_ANNOTATION);
  // Blackswan's masks of `indices` for `sequence`.
  void SubmitBlackswanMasks(const std::filesystem::path& data,
                            const std::string& sequence,
                            const std::vector<int64_t>& indices,
                            v1::MaskKind kind = v1::MASK_KIND_ANNOTATION);

  // 0, 1, ..., count - 1.
  static std::vector<int64_t> FirstFrames(int count);

  testing::ScopedTempDir dir_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<v1::LabellingService::Stub> labelling_;
  std::unique_ptr<v1::SegmentationService::Stub> segmentation_;
};

}  // namespace transeg::server

#endif  // TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_
