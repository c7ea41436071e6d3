// File: tests/server/server_fixture.h
//
// ServerFixture: the real transeg Server on 127.0.0.1:0 over a temporary
// store, with a stub for each service, and the DAVIS blackswan uploads that
// the service tests share (frames as JPEG, masks as DAVIS palette PNGs, 854 x
// 480). Used by tests/server/*_test.cc; every helper ASSERTs, so call it
// through ASSERT_NO_FATAL_FAILURE where the rest of the test depends on it.
#ifndef TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_
#define TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/testing/sample_data.h"
#include "transeg/v1/labelling.grpc.pb.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {

// Blackswan's frame `t` and its DAVIS annotation under the sample data.
std::filesystem::path BlackswanFramePath(const std::filesystem::path& data,
                                         int t);
std::filesystem::path BlackswanMaskPath(const std::filesystem::path& data,
                                        int t);

class ServerFixture : public ::testing::Test {
 protected:
  // (Re)starts the server over the fixture's store (dir_/store): `options`
  // with the listen address, metrics address and data_dir replaced.
  void StartServer(ServerOptions options = {});

  // Uploads blackswan frames `indices` (each under its own index) as
  // `sequence` in one UploadSequence call.
  void UploadBlackswan(const std::filesystem::path& data,
                       const std::string& sequence,
                       const std::vector<int>& indices);
  // Submits blackswan's DAVIS masks of `indices` as `kind`, in one call.
  void SubmitBlackswanMasks(const std::filesystem::path& data,
                            const std::string& sequence,
                            const std::vector<int>& indices,
                            v1::MaskKind kind = v1::MASK_KIND_ANNOTATION);

  // 0, 1, ..., count - 1.
  static std::vector<int> FirstFrames(int count);

  testing::ScopedTempDir dir_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<v1::LabellingService::Stub> labelling_;
  std::unique_ptr<v1::SegmentationService::Stub> segmentation_;
};

}  // namespace transeg::server

#endif  // TRANSEG_TESTS_SERVER_SERVER_FIXTURE_H_
