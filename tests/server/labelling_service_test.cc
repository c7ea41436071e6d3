// Integration test: the real server on 127.0.0.1:0, driven through the
// generated stubs and the typed client, uploading the real DAVIS blackswan
// sequence (50 frames) and a catalogue of bad inputs.

#include <chrono>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/io/frame_source.h"
#include "client/rpc/client.h"
#include "client/rpc/uploader.h"
#include "core/data/ontology.h"
#include "core/io/file.h"
#include "core/store/sqlite_store.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"
#include "transeg/v1/labelling.grpc.pb.h"

namespace transeg::server {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kMaxFrameBytes = 1
                                   << 20;  // small, to test the limits cheaply

std::string Png(int width, int height, int seed) {
  return testing::NoisePng(width, height, seed);
}

class LabellingServiceTest : public ::testing::Test {
 protected:
  void SetUp() override { StartServer(); }

  // Metrics are off unless asked for (one more port per server).
  void StartServer(bool with_metrics = false) {
    ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = with_metrics ? "127.0.0.1:0" : "";
    options.data_dir = data_dir_.path();
    options.max_frame_bytes = kMaxFrameBytes;
    absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    channel_ = grpc::CreateChannel(server_->target(),
                                   grpc::InsecureChannelCredentials());
    stub_ = v1::LabellingService::NewStub(channel_);
    client_ = client::Client::Connect(server_->target());
  }

  void StopServer() {
    client_.reset();
    stub_.reset();
    channel_.reset();
    server_.reset();
  }

  // Uploads `frames` on one stream; returns the final status and summary.
  grpc::Status Upload(const std::vector<v1::Frame>& frames,
                      v1::UploadSummary* summary) {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientWriter<v1::Frame>> writer =
        stub_->UploadSequence(&context, summary);
    for (const v1::Frame& frame : frames) {
      if (!writer->Write(frame)) break;
    }
    writer->WritesDone();
    return writer->Finish();
  }

  std::vector<v1::Frame> BlackswanFrames(const std::filesystem::path& data) {
    std::vector<v1::Frame> frames;
    const auto dir = data / "davis2016/JPEGImages/480p/blackswan";
    for (int i = 0; i < 50; ++i) {
      absl::StatusOr<std::string> bytes =
          io::ReadFileBytes(dir / absl::StrFormat("%05d.jpg", i));
      EXPECT_TRUE(bytes.ok()) << bytes.status();
      frames.push_back(MakeFrame("blackswan", i, *bytes));
    }
    return frames;
  }

  testing::ScopedTempDir data_dir_;
  std::unique_ptr<Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::LabellingService::Stub> stub_;
  std::unique_ptr<client::Client> client_;
};

TEST_F(LabellingServiceTest, UploadsBlackswanAndServesItBack) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<v1::Frame> frames = BlackswanFrames(data);
  v1::UploadSummary summary;
  grpc::Status status = Upload(frames, &summary);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(summary.frames_stored(), 50);
  EXPECT_EQ(summary.frames_already_present(), 0);
  ASSERT_EQ(summary.sequences_size(), 1);
  EXPECT_EQ(summary.sequences(0).frame_count(), 50);

  absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("blackswan");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->width(), 854);
  EXPECT_EQ(info->height(), 480);
  ASSERT_EQ(info->stored_ranges_size(), 1);
  EXPECT_EQ(info->stored_ranges(0).begin(), 0);
  EXPECT_EQ(info->stored_ranges(0).end(), 50);

  // GetFrames returns the exact bytes, in order.
  int64_t expected = 0;
  v1::GetFramesRequest request;
  request.set_sequence_id("blackswan");
  absl::Status streamed = client_->GetFrames(request, [&](v1::Frame& frame) {
    EXPECT_EQ(frame.index(), expected);
    EXPECT_EQ(frame.image(), frames[expected].image()) << "frame " << expected;
    ++expected;
    return true;
  });
  ASSERT_TRUE(streamed.ok()) << streamed;
  EXPECT_EQ(expected, 50);

  // Explicit indices; an index that is not stored is OUT_OF_RANGE.
  request.add_indices(7);
  request.add_indices(3);
  std::vector<int64_t> got;
  ASSERT_TRUE(client_
                  ->GetFrames(request,
                              [&](v1::Frame& f) {
                                got.push_back(f.index());
                                return true;
                              })
                  .ok());
  EXPECT_EQ(got, (std::vector<int64_t>{3, 7}));
  request.add_indices(50);
  EXPECT_EQ(client_->GetFrames(request, [](v1::Frame&) { return true; }).code(),
            absl::StatusCode::kOutOfRange);

  // Re-sending the same frames is a no-op.
  v1::UploadSummary again;
  ASSERT_TRUE(Upload({frames[0], frames[1]}, &again).ok());
  EXPECT_EQ(again.frames_stored(), 0);
  EXPECT_EQ(again.frames_already_present(), 2);
}

TEST_F(LabellingServiceTest, FramesSurviveRestartAndReuploadSendsNothing) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const auto dir = data / "davis2016/JPEGImages/480p/blackswan";
  absl::StatusOr<std::unique_ptr<client::FrameSource>> source =
      client::OpenFrameSource(dir);
  ASSERT_TRUE(source.ok());
  client::UploadOptions options;
  options.sequence_id = "blackswan";
  options.show_progress = false;
  absl::StatusOr<client::UploadReport> first =
      client::UploadFrames(*client_, **source, options);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->frames_sent, 50);
  EXPECT_EQ(first->frames_stored, 50);

  StopServer();
  StartServer();
  absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("blackswan");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count(), 50);

  source = client::OpenFrameSource(dir);
  ASSERT_TRUE(source.ok());
  absl::StatusOr<client::UploadReport> second =
      client::UploadFrames(*client_, **source, options);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->frames_sent, 0);
  EXPECT_EQ(second->frames_skipped, 50);
  EXPECT_EQ(second->sequence.frame_count(), 50);
}

TEST_F(LabellingServiceTest, ResumesAPartialUpload) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<v1::Frame> frames = BlackswanFrames(data);
  v1::UploadSummary summary;
  ASSERT_TRUE(Upload({frames.begin(), frames.begin() + 20}, &summary).ok());
  absl::StatusOr<std::unique_ptr<client::FrameSource>> source =
      client::OpenFrameSource(data / "davis2016/JPEGImages/480p/blackswan");
  ASSERT_TRUE(source.ok());
  client::UploadOptions options;
  options.sequence_id = "blackswan";
  options.show_progress = false;
  absl::StatusOr<client::UploadReport> report =
      client::UploadFrames(*client_, **source, options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->frames_skipped, 20);
  EXPECT_EQ(report->frames_sent, 30);
  EXPECT_EQ(report->sequence.frame_count(), 50);
}

TEST_F(LabellingServiceTest, BadInputsGetPreciseCodesAndKeepEarlierFrames) {
  const std::string good = Png(64, 48, 1);
  v1::UploadSummary summary;
  ASSERT_TRUE(Upload({MakeFrame("seq", 0, good)}, &summary).ok());

  struct Case {
    const char* why;
    v1::Frame frame;
    grpc::StatusCode code;
    const char* names;  // text the message must contain ("" = gRPC's own)
  };
  const std::string oversized(2 * kMaxFrameBytes, 'x');
  const std::string jpeg = testing::NoiseJpeg(64, 48, 4);
  std::string below_limit = Png(64, 48, 2);
  below_limit.resize(kMaxFrameBytes - 1000,
                     '\0');  // valid PNG header, junk tail
  const Case cases[] = {
      {"undecodable", MakeFrame("seq", 5, "definitely not an image"),
       grpc::StatusCode::INVALID_ARGUMENT, "seq/5"},
      {"empty", MakeFrame("seq", 6, ""), grpc::StatusCode::INVALID_ARGUMENT,
       "seq/6"},
      {"negative index", MakeFrame("seq", -3, good),
       grpc::StatusCode::INVALID_ARGUMENT, "seq/-3"},
      {"other size", MakeFrame("seq", 7, Png(65, 48, 3)),
       grpc::StatusCode::INVALID_ARGUMENT, "seq/7"},
      {"bad sequence id", MakeFrame("no spaces", 1, good),
       grpc::StatusCode::INVALID_ARGUMENT, "no spaces/1"},
      {"different bytes", MakeFrame("seq", 0, Png(64, 48, 9)),
       grpc::StatusCode::ALREADY_EXISTS, "seq/0"},
      {"oversized message", MakeFrame("seq", 8, oversized),
       grpc::StatusCode::RESOURCE_EXHAUSTED, ""},
      // A robot's frame cut short decodes in OpenCV to a grey-filled image;
      // it is refused, naming the frame and libjpeg's complaint.
      {"jpeg cut in half",
       MakeFrame("seq", 9, testing::CutJpeg(jpeg, jpeg.size() / 2)),
       grpc::StatusCode::INVALID_ARGUMENT,
       "frame seq/9: jpeg image does not decode: Premature end of JPEG file"},
      {"jpeg headers only",
       MakeFrame("seq", 10, testing::JpegHeadersOnly(jpeg)),
       grpc::StatusCode::INVALID_ARGUMENT,
       "frame seq/10: jpeg image does not decode: Premature end of JPEG file"},
      // Under 2^27 pixels, but far above what a camera sends: refused from
      // the header, before ~380 MiB are decoded.
      {"11000x11000 declared",
       MakeFrame("seq", 11, testing::JpegDeclaring(jpeg, 11000, 11000)),
       grpc::StatusCode::INVALID_ARGUMENT,
       "frame seq/11: jpeg image declares 11000x11000 = 121000000 pixels, "
       "more than the limit of 33554432"},
  };
  for (const Case& c : cases) {
    // Two good frames first: they must stay stored after the bad one.
    const int64_t base = 100 + 10 * (&c - cases);
    std::vector<v1::Frame> stream = {
        MakeFrame("seq", base, Png(64, 48, base)),
        MakeFrame("seq", base + 1, Png(64, 48, base + 1)), c.frame};
    v1::UploadSummary s;
    grpc::Status status = Upload(stream, &s);
    EXPECT_EQ(status.error_code(), c.code)
        << c.why << ": " << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr(c.names)) << c.why;
    absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("seq");
    ASSERT_TRUE(info.ok()) << c.why;
    v1::GetFramesRequest request;
    request.set_sequence_id("seq");
    request.add_indices(base);
    request.add_indices(base + 1);
    request.set_metadata_only(true);
    EXPECT_TRUE(
        client_->GetFrames(request, [](v1::Frame&) { return true; }).ok())
        << c.why << ": frames acknowledged before the bad one were lost";
  }
  // The server keeps serving, and nothing bad was stored.
  absl::StatusOr<v1::SequenceInfo> info = client_->GetSequence("seq");
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->frame_count(),
            1 + 2 * static_cast<int64_t>(std::size(cases)));
  v1::GetFramesRequest request;
  request.set_sequence_id("seq");
  request.add_indices(0);
  std::string stored;
  ASSERT_TRUE(client_
                  ->GetFrames(request,
                              [&](v1::Frame& f) {
                                stored = f.image();
                                return true;
                              })
                  .ok());
  EXPECT_EQ(stored, good);
}

v1::Mask MakeMask(const std::string& sequence, int64_t index, std::string png,
                  const std::string& ontology = "davis", int width = 854,
                  int height = 480) {
  v1::Mask mask;
  mask.set_sequence_id(sequence);
  mask.set_index(index);
  mask.set_ontology(ontology);
  mask.set_annotator("test-annotator");
  mask.mutable_labels()->set_width(width);
  mask.mutable_labels()->set_height(height);
  mask.mutable_labels()->set_png(std::move(png));
  return mask;
}

// An RLE mask of a 854 x 480 frame: object 1 on the first `ones` pixels.
v1::Mask RleMask(const std::string& sequence, int64_t index, uint32_t ones,
                 uint32_t total = 854 * 480) {
  v1::Mask mask = MakeMask(sequence, index, "");
  v1::RunLengthLabels* rle = mask.mutable_labels()->mutable_rle();
  rle->add_ids(1);
  rle->add_lengths(ones);
  rle->add_ids(0);
  rle->add_lengths(total - ones);
  return mask;
}

TEST_F(LabellingServiceTest, SubmitMasksStoresRealDavisMasksDurably) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const std::vector<v1::Frame> frames = BlackswanFrames(data);
  v1::UploadSummary summary;
  ASSERT_TRUE(Upload({frames[0], frames[10], frames[20]}, &summary).ok());
  const auto annotations = data / "davis2016/Annotations/480p/blackswan";
  std::vector<v1::Mask> masks;
  for (int i : {0, 10, 20}) {
    masks.push_back(MakeMask(
        "blackswan", i,
        *io::ReadFileBytes(annotations / absl::StrFormat("%05d.png", i))));
  }
  auto submit = [&](const std::vector<v1::Mask>& batch, v1::MaskReceipt* out) {
    grpc::ClientContext context;
    auto writer = stub_->SubmitMasks(&context, out);
    for (const v1::Mask& m : batch) {
      if (!writer->Write(m)) break;
    }
    writer->WritesDone();
    return writer->Finish();
  };
  v1::MaskReceipt receipt;
  grpc::Status status = submit(masks, &receipt);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(receipt.masks_stored(), 3);
  // Sending them again is idempotent.
  v1::MaskReceipt again;
  ASSERT_TRUE(submit(masks, &again).ok());
  EXPECT_EQ(again.masks_stored(), 0);
  EXPECT_EQ(again.masks_unchanged(), 3);

  // Each bad mask gets its code, naming the frame; earlier ones stay.
  struct Case {
    const char* why;
    v1::Mask mask;
    grpc::StatusCode code;
  };
  const Case cases[] = {
      {"unknown sequence", MakeMask("ghost", 0, masks[0].labels().png()),
       grpc::StatusCode::NOT_FOUND},
      {"frame not stored", MakeMask("blackswan", 5, masks[0].labels().png()),
       grpc::StatusCode::OUT_OF_RANGE},
      {"declared size differs from the PNG",
       MakeMask("blackswan", 0, testing::GreyPng(100, 100, 0)),
       grpc::StatusCode::INVALID_ARGUMENT},
      {"other size than the frame",
       MakeMask("blackswan", 0, testing::GreyPng(100, 100, 0), "davis", 100,
                100),
       grpc::StatusCode::INVALID_ARGUMENT},
      {"rle runs do not cover the frame", RleMask("blackswan", 0, 10, 1000),
       grpc::StatusCode::INVALID_ARGUMENT},
      {"undecodable", MakeMask("blackswan", 0, "not a png"),
       grpc::StatusCode::INVALID_ARGUMENT},
      {"unknown ontology",
       MakeMask("blackswan", 0, masks[0].labels().png(), "/etc/passwd"),
       grpc::StatusCode::INVALID_ARGUMENT},
      {"id outside the ontology",
       MakeMask("blackswan", 0, testing::GreyPng(854, 480, 2), "rellis"),
       grpc::StatusCode::INVALID_ARGUMENT},
  };
  for (const Case& c : cases) {
    v1::MaskReceipt r;
    grpc::Status s = submit({masks[1], c.mask}, &r);
    EXPECT_EQ(s.error_code(), c.code) << c.why << ": " << s.error_message();
    EXPECT_THAT(s.error_message(), HasSubstr(absl::StrCat("/", c.mask.index())))
        << c.why;
    EXPECT_EQ(r.masks_unchanged(), 0) << c.why;  // no receipt on error
  }

  // An RLE mask is accepted and stored as a grey id PNG.
  v1::MaskReceipt rle_receipt;
  ASSERT_TRUE(submit({RleMask("blackswan", 20, 854 * 3)}, &rle_receipt).ok());
  EXPECT_EQ(rle_receipt.masks_stored(), 1);

  // After the server stops, the store holds the masks, byte for byte (read
  // directly: no RPC returns masks yet).
  StopServer();
  auto store = store::OpenSqliteStore({.data_dir = data_dir_.path()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<std::vector<store::MaskRecord>> stored =
      (*store)->ListMasks("blackswan", store::MaskKind::kAnnotation);
  ASSERT_TRUE(stored.ok()) << stored.status();
  ASSERT_EQ(stored->size(), 3u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_EQ((*stored)[k].author, "test-annotator");
    EXPECT_EQ(*(*store)->ReadMask("blackswan", (*stored)[k].index,
                                  store::MaskKind::kAnnotation),
              masks[k].labels().png());
  }
  // Frame 20's mask is now the RLE one: object 1 on the first three rows.
  absl::StatusOr<cv::Mat> rle_ids = data::DecodeLabelMap(
      *(*store)->ReadMask("blackswan", 20, store::MaskKind::kAnnotation),
      data::Ontology::Davis());
  ASSERT_TRUE(rle_ids.ok()) << rle_ids.status();
  EXPECT_EQ(cv::countNonZero(*rle_ids), 854 * 3);
  EXPECT_EQ(cv::countNonZero(rle_ids->rowRange(0, 3)), 854 * 3);
}

TEST_F(LabellingServiceTest, UnknownSequenceIsNotFound) {
  EXPECT_EQ(client_->GetSequence("ghost").status().code(),
            absl::StatusCode::kNotFound);
  v1::GetFramesRequest request;
  request.set_sequence_id("ghost");
  EXPECT_EQ(client_->GetFrames(request, [](v1::Frame&) { return true; }).code(),
            absl::StatusCode::kNotFound);
}

TEST_F(LabellingServiceTest, HealthReportsEachService) {
  EXPECT_TRUE(*client_->IsServing(""));
  EXPECT_TRUE(*client_->IsServing("transeg.v1.LabellingService"));
  EXPECT_TRUE(*client_->IsServing("transeg.v1.SegmentationService"));
  EXPECT_EQ(client_->IsServing("transeg.v1.Nope").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(LabellingServiceTest, SelectFramesWithoutSequencesIsInvalid) {
  // The rest of SelectFrames is in selection_service_test.cc.
  grpc::ClientContext context;
  v1::SelectRequest request;
  std::unique_ptr<grpc::ClientReader<v1::Pick>> reader =
      stub_->SelectFrames(&context, request);
  v1::Pick pick;
  EXPECT_FALSE(reader->Read(&pick));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(LabellingServiceTest, ExportsPrometheusMetrics) {
  StopServer();
  StartServer(/*with_metrics=*/true);
  v1::UploadSummary summary;
  ASSERT_TRUE(Upload({MakeFrame("m", 0, Png(16, 16, 1)),
                      MakeFrame("m", 1, Png(16, 16, 2))},
                     &summary)
                  .ok());
  ASSERT_FALSE(client_->GetSequence("absent").ok());
  const std::string upload =
      "transeg_rpc_duration_seconds_count{code=\"OK\",method="
      "\"UploadSequence\",service=\"transeg.v1.LabellingService\"} 1";
  const std::string get =
      "transeg_rpc_duration_seconds_count{code=\"NOT_FOUND\",method="
      "\"GetSequence\",service=\"transeg.v1.LabellingService\"} 1";
  // A call is timed at the later of its status and gRPC's close
  // (POST_RECV_CLOSE), which may trail the client's receipt of the status
  // on a loaded machine: wait for both calls to be recorded.
  std::string page;
  for (int attempt = 0; attempt < 100; ++attempt) {
    page = HttpGet(server_->metrics_port(), "/metrics");
    if (page.find(upload) != std::string::npos &&
        page.find(get) != std::string::npos) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_THAT(page, HasSubstr("transeg_frames_ingested_total 2"));
  EXPECT_THAT(page, HasSubstr("transeg_ingested_bytes_total"));
  EXPECT_THAT(page, HasSubstr(upload));
  EXPECT_THAT(page, HasSubstr(get));
}

}  // namespace
}  // namespace transeg::server
