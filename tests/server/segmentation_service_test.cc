// Integration test: the real server on 127.0.0.1:0, driven through the
// generated SegmentationService stub. Score on hand-made pairs with
// hand-computed IoU and on the real DAVIS blackswan sequence against
// core/eval; ExtractFeatures against core/features and core/vit directly;
// and a catalogue of bad inputs, each with its code, after which the server
// still serves.
#include "server/rpc/segmentation_service.h"

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "core/eval/score.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/io/file.h"
#include "core/io/image.h"
#include "core/vit/attention_maps.h"
#include "core/vit/features_export.h"
#include "core/vit/vit_model.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "server/models/model_directory.h"
#include "server/ops/call_limit.h"
#include "server/ops/telemetry.h"
#include "server/server.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"
#include "transeg/v1/segmentation.grpc.pb.h"

namespace transeg::server {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

const fs::path kMiniVit = "tests/testdata/vit/mini_dino.safetensors";

// A w x h label map from row-major ids.
cv::Mat Ids(int width, int height, const std::vector<uint8_t>& ids) {
  return cv::Mat(height, width, CV_8UC1, const_cast<uint8_t*>(ids.data()))
      .clone();
}

v1::LabelMap RleMap(int width, int height, const std::vector<uint32_t>& ids,
                    const std::vector<uint32_t>& lengths) {
  v1::LabelMap map;
  map.set_width(width);
  map.set_height(height);
  for (uint32_t id : ids) map.mutable_rle()->add_ids(id);
  for (uint32_t length : lengths) map.mutable_rle()->add_lengths(length);
  return map;
}

v1::LabelMap PngMap(int width, int height, std::string png) {
  v1::LabelMap map;
  map.set_width(width);
  map.set_height(height);
  map.set_png(std::move(png));
  return map;
}

// An 8-bit grey PNG of `ids`.
std::string GreyPng(const cv::Mat& ids) {
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(".png", ids, bytes));
  return std::string(bytes.begin(), bytes.end());
}

// An 8-bit palette PNG of `ids` with the RELLIS-3D colours.
std::string PalettePng(const cv::Mat& ids, const fs::path& dir) {
  const fs::path path = dir / "palette.png";
  EXPECT_TRUE(
      data::WriteIndexedPng(path, ids, data::Ontology::Rellis3d().Palette())
          .ok());
  absl::StatusOr<std::string> bytes = io::ReadFileBytes(path);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : "";
}

v1::LabelPair Pair(const std::string& name, v1::LabelMap prediction,
                   v1::LabelMap ground_truth) {
  v1::LabelPair pair;
  pair.set_name(name);
  *pair.mutable_prediction() = std::move(prediction);
  *pair.mutable_ground_truth() = std::move(ground_truth);
  return pair;
}

std::vector<int64_t> Shape(const v1::Tensor& tensor) {
  return {tensor.shape().begin(), tensor.shape().end()};
}

std::string Bytes(const float* values, size_t count) {
  return std::string(reinterpret_cast<const char*>(values),
                     count * sizeof(float));
}

class SegmentationServiceTest : public ::testing::Test {
 protected:
  void SetUp() override { StartServer(fs::path()); }

  void StartServer(const fs::path& model_dir) {
    stub_.reset();
    server_.reset();
    ServerOptions options;
    options.listen_address = "127.0.0.1:0";
    options.metrics_address = "";
    options.data_dir = data_dir_.path() / "store";
    options.model_dir = model_dir;
    absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    stub_ = v1::SegmentationService::NewStub(grpc::CreateChannel(
        server_->target(), grpc::InsecureChannelCredentials()));
  }

  // Copies `weights` into a model directory as "<name>.safetensors" and
  // restarts; returns the copy.
  fs::path StartServerWithVit(const fs::path& weights = kMiniVit,
                              const std::string& name = "mini") {
    const fs::path dir = data_dir_.path() / "models";
    fs::create_directories(dir);
    const fs::path copy = dir / (name + ".safetensors");
    fs::copy_file(weights, copy, fs::copy_options::overwrite_existing);
    StartServer(dir);
    return copy;
  }

  // A ViT served as `name`, the DAVIS frame the ViT tests use, and the
  // same weights loaded in-process (what the replies are compared with).
  struct ServedVit {
    std::string jpeg;
    cv::Mat bgr;
    std::unique_ptr<vit::VitModel> model;
  };
  // StartServerWithVit(weights, name), then fills `out`; a failure is fatal
  // to the calling test (check HasFatalFailure()).
  void ServeVitOnDavisFrame(const fs::path& data, const fs::path& weights,
                            const std::string& name, ServedVit* out) {
    const fs::path copy = StartServerWithVit(weights, name);
    absl::StatusOr<std::string> jpeg = io::ReadFileBytes(
        data / "davis2016/JPEGImages/480p/blackswan/00010.jpg");
    ASSERT_TRUE(jpeg.ok()) << jpeg.status();
    absl::StatusOr<cv::Mat> bgr = io::DecodeImage(*jpeg);
    ASSERT_TRUE(bgr.ok()) << bgr.status();
    absl::StatusOr<std::unique_ptr<vit::VitModel>> model =
        vit::VitModel::Load(copy, {});
    ASSERT_TRUE(model.ok()) << model.status();
    *out = {.jpeg = *std::move(jpeg),
            .bgr = *std::move(bgr),
            .model = *std::move(model)};
  }

  grpc::Status Score(const v1::ScoreRequest& request, v1::ScoreReport* report) {
    grpc::ClientContext context;
    return stub_->Score(&context, request, report);
  }

  grpc::Status Extract(const v1::ExtractFeaturesRequest& request,
                       v1::ExtractFeaturesResponse* response) {
    grpc::ClientContext context;
    return stub_->ExtractFeatures(&context, request, response);
  }

  // Two pairs in RELLIS-3D raw ids (0 void, 3 grass, 4 tree), mixing RLE,
  // grey PNG and palette PNG:
  //   a (4x1): gt 3 3 3 4, pred 3 3 4 4
  //   b (2x2): gt 4 4 / 0 3, pred 4 3 / 3 3 (the void pixel is skipped)
  // grass: tp 2+1, fp 0+1 (b's second pixel), fn 1+0 -> IoU 3/5, gt 4 px
  // tree:  tp 1+1, fp 1+0 (a's third pixel), fn 0+1 -> IoU 2/4, gt 3 px
  // mIoU (0.6 + 0.5) / 2 = 0.55; pixel accuracy 5 correct / 7 valid.
  v1::ScoreRequest HandMadeRequest() {
    v1::ScoreRequest request;
    v1::LabelPairs* pairs = request.mutable_pairs();
    *pairs->add_pairs() =
        Pair("a", PngMap(4, 1, GreyPng(Ids(4, 1, {3, 3, 4, 4}))),
             RleMap(4, 1, {3, 4}, {3, 1}));
    *pairs->add_pairs() = Pair(
        "b", RleMap(2, 2, {4, 3}, {1, 3}),
        PngMap(2, 2, PalettePng(Ids(2, 2, {4, 4, 0, 3}), data_dir_.path())));
    return request;
  }

  testing::ScopedTempDir data_dir_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<v1::SegmentationService::Stub> stub_;
};

TEST_F(SegmentationServiceTest, ScoresMiouOfHandMadePairs) {
  v1::ScoreRequest request = HandMadeRequest();
  request.set_metric(v1::METRIC_MIOU);
  v1::ScoreReport report;
  const grpc::Status status = Score(request, &report);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(report.per_class_size(), 2);
  EXPECT_EQ(report.per_class(0).class_id(), 3);
  EXPECT_EQ(report.per_class(0).name(), "grass");
  EXPECT_DOUBLE_EQ(report.per_class(0).iou(), 3.0 / 5.0);
  EXPECT_EQ(report.per_class(0).gt_pixels(), 4);
  EXPECT_EQ(report.per_class(1).class_id(), 4);
  EXPECT_EQ(report.per_class(1).name(), "tree");
  EXPECT_DOUBLE_EQ(report.per_class(1).iou(), 2.0 / 4.0);
  EXPECT_EQ(report.per_class(1).gt_pixels(), 3);
  EXPECT_DOUBLE_EQ(report.miou(), 0.55);
  EXPECT_DOUBLE_EQ(report.pixel_accuracy(), 5.0 / 7.0);
  EXPECT_EQ(report.frames(), 2);

  // The default metric is mIoU, the default ontology rellis.
  request.clear_metric();
  v1::ScoreReport defaulted;
  ASSERT_TRUE(Score(request, &defaulted).ok());
  EXPECT_DOUBLE_EQ(defaulted.miou(), 0.55);
}

TEST_F(SegmentationServiceTest, PredictionOfAnotherSizeIsResizedNearest) {
  // pred 2x1 "3 4" upsampled to 4x1 is "3 3 4 4": all correct.
  v1::ScoreRequest request;
  *request.mutable_pairs()->add_pairs() =
      Pair("a", RleMap(2, 1, {3, 4}, {1, 1}), RleMap(4, 1, {3, 4}, {2, 2}));
  v1::ScoreReport report;
  ASSERT_TRUE(Score(request, &report).ok());
  EXPECT_DOUBLE_EQ(report.miou(), 1.0);
  EXPECT_DOUBLE_EQ(report.pixel_accuracy(), 1.0);
}

TEST_F(SegmentationServiceTest, JfOfDavisPairsAgreesWithCoreEval) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const fs::path pred_dir = data / "davis2016/osvos-results/blackswan";
  const fs::path gt_dir = data / "davis2016/Annotations/480p/blackswan";
  absl::StatusOr<eval::JfReport> expected =
      eval::ScoreVideoObjects(pred_dir, gt_dir);
  ASSERT_TRUE(expected.ok()) << expected.status();

  v1::ScoreRequest request;
  request.set_metric(v1::METRIC_JF);
  int frames = 0;
  for (; fs::exists(gt_dir / absl::StrFormat("%05d.png", frames)); ++frames) {
    const std::string name = absl::StrFormat("%05d.png", frames);
    absl::StatusOr<std::string> pred = io::ReadFileBytes(pred_dir / name);
    absl::StatusOr<std::string> gt = io::ReadFileBytes(gt_dir / name);
    ASSERT_TRUE(pred.ok() && gt.ok()) << name;
    absl::StatusOr<data::IndexedLabels> size = data::DecodeIndexedPng(*gt);
    ASSERT_TRUE(size.ok()) << size.status();
    const int w = size->ids.cols, h = size->ids.rows;
    *request.mutable_pairs()->add_pairs() =
        Pair(name, PngMap(w, h, *pred), PngMap(w, h, *gt));
  }
  ASSERT_EQ(frames, 50);
  v1::ScoreReport report;
  const grpc::Status status = Score(request, &report);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const eval::DavisSummary& s = expected->summary;
  EXPECT_NEAR(report.j().mean(), s.j.mean, 1e-9);
  EXPECT_NEAR(report.j().recall(), s.j.recall, 1e-9);
  EXPECT_NEAR(report.j().decay(), s.j.decay, 1e-9);
  EXPECT_NEAR(report.f().mean(), s.f.mean, 1e-9);
  EXPECT_NEAR(report.f().recall(), s.f.recall, 1e-9);
  EXPECT_NEAR(report.f().decay(), s.f.decay, 1e-9);
  EXPECT_NEAR(report.j_and_f(), s.j_and_f, 1e-9);
  EXPECT_EQ(report.frames(), 48);  // first and last are not scored
  // OSVOS on blackswan is good but not perfect: a real score.
  EXPECT_GT(report.j_and_f(), 0.5);
  EXPECT_LT(report.j_and_f(), 1.0);
}

TEST_F(SegmentationServiceTest, BadScoreInputsGetTheirCodes) {
  struct Case {
    std::string what;
    v1::ScoreRequest request;
    grpc::StatusCode code;
    std::string message;
  };
  std::vector<Case> cases;
  auto one_pair = [](v1::LabelMap prediction, v1::LabelMap ground_truth) {
    v1::ScoreRequest request;
    *request.mutable_pairs()->add_pairs() =
        Pair("p0", std::move(prediction), std::move(ground_truth));
    return request;
  };
  const v1::LabelMap good = RleMap(4, 1, {3}, {4});
  cases.push_back({"empty", v1::ScoreRequest(),
                   grpc::StatusCode::INVALID_ARGUMENT, "no pairs"});
  v1::ScoreRequest stored;
  stored.set_sequence_id("blackswan");
  // The sequence form over a sequence the store does not hold
  // (propagation_service_test covers the stored cases).
  cases.push_back({"sequence form, unknown sequence", stored,
                   grpc::StatusCode::NOT_FOUND, "blackswan"});
  cases.push_back({"bad png", one_pair(PngMap(4, 1, "not a png"), good),
                   grpc::StatusCode::INVALID_ARGUMENT,
                   "pair 0 (\"p0\") prediction"});
  cases.push_back({"rle sum", one_pair(good, RleMap(4, 1, {3}, {3})),
                   grpc::StatusCode::INVALID_ARGUMENT, "sum to 3 pixels"});
  cases.push_back({"rle counts", one_pair(good, RleMap(4, 1, {3, 4}, {4})),
                   grpc::StatusCode::INVALID_ARGUMENT, "2 ids but 1 lengths"});
  cases.push_back({"rle id over 255", one_pair(RleMap(4, 1, {300}, {4}), good),
                   grpc::StatusCode::INVALID_ARGUMENT, "id 300"});
  cases.push_back(
      {"png size",
       one_pair(PngMap(5, 1, GreyPng(Ids(4, 1, {3, 3, 3, 3}))), good),
       grpc::StatusCode::INVALID_ARGUMENT, "the png is 4x1"});
  cases.push_back({"no size", one_pair(good, RleMap(0, 1, {3}, {0})),
                   grpc::StatusCode::INVALID_ARGUMENT, "must be positive"});
  // RELLIS-3D raw ids have no class 2.
  cases.push_back({"unknown id (rle)", one_pair(RleMap(4, 1, {2}, {4}), good),
                   grpc::StatusCode::INVALID_ARGUMENT,
                   "pair 0 (\"p0\") prediction: rle run 0: id 2 is no class"});
  cases.push_back(
      {"unknown id (png)",
       one_pair(good, PngMap(4, 1, GreyPng(Ids(4, 1, {3, 2, 3, 3})))),
       grpc::StatusCode::INVALID_ARGUMENT,
       "pair 0 (\"p0\") ground truth: id 2 is no class"});
  v1::ScoreRequest farm = one_pair(good, good);
  farm.set_ontology("farm");
  cases.push_back({"unknown ontology", farm, grpc::StatusCode::INVALID_ARGUMENT,
                   "unknown ontology 'farm'"});
  v1::ScoreRequest path = one_pair(good, good);
  path.set_ontology("/etc/passwd");
  cases.push_back({"ontology path", path, grpc::StatusCode::INVALID_ARGUMENT,
                   "unknown ontology"});
  v1::ScoreRequest short_jf = one_pair(good, good);
  short_jf.set_metric(v1::METRIC_JF);
  short_jf.set_ontology("rellis");
  cases.push_back({"jf of one pair", short_jf,
                   grpc::StatusCode::INVALID_ARGUMENT, "at least 3 pairs"});

  for (const Case& c : cases) {
    v1::ScoreReport report;
    const grpc::Status status = Score(c.request, &report);
    EXPECT_EQ(status.error_code(), c.code)
        << c.what << ": " << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr(c.message)) << c.what;
  }
  // Still serving.
  v1::ScoreReport report;
  ASSERT_TRUE(Score(HandMadeRequest(), &report).ok());
  EXPECT_DOUBLE_EQ(report.miou(), 0.55);
}

TEST_F(SegmentationServiceTest, BuiltinFeaturesOfARealFrame) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  absl::StatusOr<std::string> jpeg =
      io::ReadFileBytes(data / "davis2016/JPEGImages/480p/blackswan/00000.jpg");
  ASSERT_TRUE(jpeg.ok()) << jpeg.status();
  auto builtin = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(builtin.ok());
  absl::StatusOr<cv::Mat> bgr = io::DecodeImage(*jpeg);
  ASSERT_TRUE(bgr.ok());
  absl::StatusOr<features::FeatureMap> expected = (*builtin)->Extract(*bgr);
  ASSERT_TRUE(expected.ok());

  v1::ExtractFeaturesRequest request;
  request.set_image(*jpeg);  // model left empty: the builtin extractor
  v1::ExtractFeaturesResponse response;
  const grpc::Status status = Extract(request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(response.model(), "builtin");
  // 854x480 with 8-pixel patches: 106 x 60 (the last 6 columns cropped).
  EXPECT_EQ(response.grid_height(), 60);
  EXPECT_EQ(response.grid_width(), 106);
  EXPECT_THAT(Shape(response.patch_tokens()),
              ElementsAre(60 * 106, features::BuiltinFeatureExtractor::kDim));
  EXPECT_THAT(Shape(response.cls_token()),
              ElementsAre(features::BuiltinFeatureExtractor::kDim));
  EXPECT_FALSE(response.has_attention());
  EXPECT_EQ(response.patch_tokens().data(),
            Bytes(expected->patches.data(), expected->patches.size()));
  EXPECT_EQ(response.cls_token().data(),
            Bytes(expected->global.data(), expected->global.size()));

  request.set_model("builtin");
  request.set_resize_height(240);
  request.set_resize_width(320);
  v1::ExtractFeaturesResponse resized;
  ASSERT_TRUE(Extract(request, &resized).ok());
  EXPECT_EQ(resized.grid_height(), 30);
  EXPECT_EQ(resized.grid_width(), 40);
  EXPECT_THAT(Shape(resized.patch_tokens()),
              ElementsAre(30 * 40, features::BuiltinFeatureExtractor::kDim));
}

TEST_F(SegmentationServiceTest, VitFeaturesEqualVitModelForward) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  ServedVit served;
  ServeVitOnDavisFrame(data, kMiniVit, "mini", &served);
  if (HasFatalFailure()) return;
  vit::ForwardOptions forward;
  forward.attention = true;
  forward.preprocess.resize = vit::ResizePolicy::kBilinear;
  forward.preprocess.height = 64;
  forward.preprocess.width = 80;
  absl::StatusOr<vit::VitOutput> expected =
      served.model->Forward(served.bgr, forward);
  ASSERT_TRUE(expected.ok()) << expected.status();
  ASSERT_TRUE(expected->attention.has_value());

  v1::ExtractFeaturesRequest request;
  request.set_image(served.jpeg);
  request.set_model("mini");
  request.set_attention(true);
  request.set_resize_height(64);
  request.set_resize_width(80);
  v1::ExtractFeaturesResponse response;
  const grpc::Status status = Extract(request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(response.model(), "mini");
  EXPECT_EQ(response.grid_height(), expected->grid_h);
  EXPECT_EQ(response.grid_width(), expected->grid_w);
  const int64_t n = expected->grid_h * expected->grid_w;
  const int64_t dim = served.model->config().embed_dim;
  EXPECT_THAT(Shape(response.patch_tokens()), ElementsAre(n, dim));
  EXPECT_THAT(Shape(response.cls_token()), ElementsAre(dim));
  const vit::AttentionMaps& a = *expected->attention;
  EXPECT_THAT(Shape(response.attention()),
              ElementsAre(a.num_heads, 1 + n, 1 + n));
  // Exact: the same code on the same bytes.
  EXPECT_EQ(
      response.patch_tokens().data(),
      Bytes(expected->patch_tokens.data(), expected->patch_tokens.size()));
  EXPECT_EQ(response.cls_token().data(),
            Bytes(expected->cls_token.data(), expected->cls_token.size()));
  EXPECT_EQ(response.attention().data(),
            Bytes(a.values.data(), a.values.size()));
  // DINO has no registers; no figures were asked for.
  EXPECT_TRUE(response.register_tokens().shape().empty());
  EXPECT_TRUE(response.register_tokens().data().empty());
  EXPECT_EQ(response.attention_maps_size(), 0);
}

// The DINOv2-with-registers test model on a DAVIS frame: the registers equal
// core's forward pass, the attention covers [CLS, registers, patches], and
// the figures are byte for byte the files `transeg attention` writes
// (vit::WriteAttentionMaps) for the same image, model and resize.
TEST_F(SegmentationServiceTest, VitRegistersAndAttentionMapsEqualCore) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  ServedVit served;
  ServeVitOnDavisFrame(data, "tests/testdata/vit/mini2_reg_hf.safetensors",
                       "reg", &served);
  if (HasFatalFailure()) return;
  const int registers = served.model->config().num_register_tokens;
  ASSERT_EQ(registers, 4);
  vit::AttentionMapsOptions maps;
  maps.features.resize_height = 98;  // 7 x 12 patches of 14
  maps.features.resize_width = 168;
  vit::FeaturesOptions features = maps.features;
  features.attention = true;
  absl::StatusOr<vit::VitOutput> expected =
      served.model->Forward(served.bgr, vit::FeaturesForwardOptions(features));
  ASSERT_TRUE(expected.ok()) << expected.status();
  testing::ScopedTempDir files;
  ASSERT_TRUE(
      vit::WriteAttentionMaps(*served.model, served.bgr, maps, files.path())
          .ok());

  v1::ExtractFeaturesRequest request;
  request.set_image(served.jpeg);
  request.set_model("reg");
  request.set_attention(true);
  request.set_attention_maps(true);
  request.set_resize_height(98);
  request.set_resize_width(168);
  v1::ExtractFeaturesResponse response;
  const grpc::Status status = Extract(request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const int64_t dim = served.model->config().embed_dim;
  const int64_t n = 7 * 12;
  EXPECT_EQ(response.grid_height(), 7);
  EXPECT_EQ(response.grid_width(), 12);
  EXPECT_THAT(Shape(response.register_tokens()), ElementsAre(registers, dim));
  EXPECT_EQ(response.register_tokens().data(),
            Bytes(expected->register_tokens.data(),
                  expected->register_tokens.size()));
  EXPECT_EQ(
      response.patch_tokens().data(),
      Bytes(expected->patch_tokens.data(), expected->patch_tokens.size()));
  const int heads = served.model->config().num_heads;
  EXPECT_THAT(Shape(response.attention()),
              ElementsAre(heads, 1 + registers + n, 1 + registers + n));

  ASSERT_EQ(response.attention_maps_size(), heads + 1);
  for (int k = 0; k <= heads; ++k) {
    const v1::AttentionMap& map = response.attention_maps(k);
    const std::string name = k == heads ? "mean" : absl::StrFormat("head%d", k);
    EXPECT_EQ(map.name(), name);
    EXPECT_EQ(map.head(), k == heads ? -1 : k);
    absl::StatusOr<std::string> heatmap =
        io::ReadFileBytes(files.path() / (name + ".png"));
    absl::StatusOr<std::string> mask =
        io::ReadFileBytes(files.path() / (name + "_mask.png"));
    ASSERT_TRUE(heatmap.ok() && mask.ok()) << name;
    EXPECT_TRUE(map.heatmap_png() == *heatmap) << name;
    EXPECT_TRUE(map.mask_png() == *mask) << name;
    // At the frame's size, not the network's.
    absl::StatusOr<cv::Mat> shown = io::DecodeImage(map.heatmap_png());
    ASSERT_TRUE(shown.ok()) << name;
    EXPECT_EQ(shown->size(), served.bgr.size()) << name;
  }
}

TEST_F(SegmentationServiceTest, AttentionMapsNeedAViTAndAPatch) {
  StartServerWithVit();
  const std::string png =
      GreyPng(Ids(64, 48, std::vector<uint8_t>(64 * 48, 7)));
  v1::ExtractFeaturesRequest request;
  request.set_model("builtin");
  request.set_image(png);
  request.set_attention_maps(true);
  v1::ExtractFeaturesResponse response;
  grpc::Status status = Extract(request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              HasSubstr("attention_maps needs a ViT model"));
  // Smaller than the mini ViT's patch of 8.
  request.set_model("mini");
  request.set_image(GreyPng(Ids(4, 4, std::vector<uint8_t>(16, 7))));
  status = Extract(request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << status.error_message();
  EXPECT_EQ(response.attention_maps_size(), 0);
  // Without attention the figures still come, and no attention tensor.
  request.set_image(png);
  status = Extract(request, &response);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_TRUE(response.attention().shape().empty());
  EXPECT_EQ(response.attention_maps_size(), 2);  // one head, the mean
}

TEST_F(SegmentationServiceTest, BadFeatureRequestsGetTheirCodes) {
  StartServerWithVit();
  const std::string png = GreyPng(Ids(4, 4, std::vector<uint8_t>(16, 7)));
  const std::string jpeg = testing::NoiseJpeg(64, 48, 3);
  struct Case {
    std::string what;
    std::string model;
    std::string image;
    bool attention;
    int resize_height;
    int resize_width;
    grpc::StatusCode code;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"unknown model", "dino_vitb8", png, false, 0, 0,
       grpc::StatusCode::NOT_FOUND,
       "no ViT model \"dino_vitb8\"; available: builtin, mini"},
      {"undecodable image", "builtin", "not an image", false, 0, 0,
       grpc::StatusCode::INVALID_ARGUMENT, ""},
      {"undecodable image (vit)", "mini", "", false, 0, 0,
       grpc::StatusCode::INVALID_ARGUMENT, ""},
      {"attention of builtin", "builtin", png, true, 0, 0,
       grpc::StatusCode::INVALID_ARGUMENT, "attention needs a ViT"},
      {"one resize side", "mini", png, false, 64, 0,
       grpc::StatusCode::INVALID_ARGUMENT, "give both sides"},
      {"negative resize", "builtin", png, false, -8, -8,
       grpc::StatusCode::INVALID_ARGUMENT, "give both sides"},
      {"smaller than a patch", "builtin", png, false, 4, 4,
       grpc::StatusCode::INVALID_ARGUMENT, ""},
      {"truncated jpeg", "builtin", testing::CutJpeg(jpeg, jpeg.size() / 2),
       false, 0, 0, grpc::StatusCode::INVALID_ARGUMENT,
       "jpeg image does not decode: Premature end of JPEG file"},
      {"jpeg headers only", "mini", testing::JpegHeadersOnly(jpeg), false, 0, 0,
       grpc::StatusCode::INVALID_ARGUMENT,
       "jpeg image does not decode: Premature end of JPEG file"},
      {"above the pixel limit", "builtin",
       testing::JpegDeclaring(jpeg, 11000, 11000), false, 0, 0,
       grpc::StatusCode::INVALID_ARGUMENT,
       "declares 11000x11000 = 121000000 pixels, more than the limit of "
       "33554432"},
  };
  for (const Case& c : cases) {
    v1::ExtractFeaturesRequest request;
    request.set_model(c.model);
    request.set_image(c.image);
    request.set_attention(c.attention);
    request.set_resize_height(c.resize_height);
    request.set_resize_width(c.resize_width);
    v1::ExtractFeaturesResponse response;
    const grpc::Status status = Extract(request, &response);
    EXPECT_EQ(status.error_code(), c.code)
        << c.what << ": " << status.error_message();
    EXPECT_THAT(status.error_message(), HasSubstr(c.message)) << c.what;
  }
  // Still serving, both kinds of model.
  for (const char* model : {"builtin", "mini"}) {
    v1::ExtractFeaturesRequest request;
    request.set_model(model);
    request.set_image(png);
    request.set_resize_height(64);
    request.set_resize_width(64);
    v1::ExtractFeaturesResponse response;
    const grpc::Status status = Extract(request, &response);
    EXPECT_TRUE(status.ok()) << model << ": " << status.error_message();
    EXPECT_EQ(response.model(), model);
  }
}

TEST_F(SegmentationServiceTest, StartFailsOnABadModelDirectory) {
  ServerOptions options;
  options.listen_address = "127.0.0.1:0";
  options.metrics_address = "";
  options.data_dir = data_dir_.path() / "store2";

  options.model_dir = data_dir_.path() / "absent";
  absl::StatusOr<std::unique_ptr<Server>> server = Server::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), absl::StatusCode::kNotFound);

  const fs::path dir = data_dir_.path() / "broken";
  fs::create_directories(dir);
  {
    std::ofstream(dir / "notes.txt") << "ignored";
    std::ofstream(dir / "broken.safetensors") << "not a weight file";
  }
  options.model_dir = dir;
  server = Server::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_THAT(std::string(server.status().message()),
              HasSubstr("broken.safetensors"));

  fs::remove(dir / "broken.safetensors");
  fs::copy_file(kMiniVit, dir / "builtin.safetensors");
  server = Server::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(server.status().message()), HasSubstr("reserved"));
}

// The service on its own gRPC server with its own metrics and limit.
class StandaloneServiceTest : public ::testing::Test {
 protected:
  void Serve(const fs::path& model_dir, int64_t max_response_bytes) {
    models_ = std::make_unique<ModelCatalog>(model_dir);
    ASSERT_TRUE(models_->Reload().ok());
    service_ = std::make_unique<SegmentationService>(
        /*store=*/nullptr, models_.get(),
        JobService{.board = board_.get(), .runner = &runner_}, &metrics_,
        &no_cap_, &no_cap_, max_response_bytes);
    StandaloneServer alone = ServeAlone(service_.get());
    ASSERT_NE(alone.server, nullptr);
    server_ = std::move(alone.server);
    stub_ = v1::SegmentationService::NewStub(alone.channel);
  }

  void TearDown() override {
    if (server_ != nullptr) server_->Shutdown();
  }

  grpc::Status Extract(const v1::ExtractFeaturesRequest& request,
                       v1::ExtractFeaturesResponse* response) {
    grpc::ClientContext context;
    return stub_->ExtractFeatures(&context, request, response);
  }

  ServerMetrics metrics_;
  CallLimit no_cap_{"calls", "no flag", 0};  // Batch calls and streams.
  // No job runs here (no store): the runner only names the replica.
  std::unique_ptr<store::JobBoard> board_ = store::NewMemoryJobBoard();
  JobRunner runner_{board_.get(), {.replica_id = "standalone"}, {}};
  std::unique_ptr<ModelCatalog> models_;
  std::unique_ptr<SegmentationService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::SegmentationService::Stub> stub_;
};

TEST_F(StandaloneServiceTest, ForwardPassesAreTimedByModel) {
  Serve(fs::path(), int64_t{1} << 20);
  v1::ExtractFeaturesRequest request;
  request.set_image(GreyPng(Ids(16, 16, std::vector<uint8_t>(256, 9))));
  for (int i = 0; i < 2; ++i) {
    v1::ExtractFeaturesResponse response;
    ASSERT_TRUE(Extract(request, &response).ok());
  }
  request.set_image("not an image");  // fails before any forward pass
  v1::ExtractFeaturesResponse response;
  EXPECT_FALSE(Extract(request, &response).ok());

  std::optional<uint64_t> observed;
  for (const prometheus::MetricFamily& family :
       metrics_.registry()->Collect()) {
    if (family.name != "transeg_model_inference_seconds") continue;
    ASSERT_EQ(family.metric.size(), 1u);
    ASSERT_EQ(family.metric[0].label.size(), 1u);
    EXPECT_EQ(family.metric[0].label[0].name, "model");
    EXPECT_EQ(family.metric[0].label[0].value, "builtin");
    observed = family.metric[0].histogram.sample_count;
    EXPECT_GT(family.metric[0].histogram.sample_sum, 0.0);
  }
  ASSERT_TRUE(observed.has_value()) << "no transeg_model_inference_seconds";
  EXPECT_EQ(*observed, 2u);
}

TEST_F(StandaloneServiceTest, RepliesOverTheMessageLimitAreRefused) {
  testing::ScopedTempDir dir;
  fs::copy_file(kMiniVit, dir.path() / "mini.safetensors");
  // mini: 8-pixel patches, D = 64. At 64x80 the patch tokens alone are
  // 80 * 64 * 4 = 20480 bytes; at 16x16 they are 4 * 64 * 4 = 1024.
  Serve(dir.path(), int64_t{16} << 10);
  v1::ExtractFeaturesRequest request;
  request.set_model("mini");
  request.set_image(GreyPng(Ids(16, 16, std::vector<uint8_t>(256, 9))));
  request.set_resize_height(64);
  request.set_resize_width(80);
  v1::ExtractFeaturesResponse response;
  const grpc::Status status = Extract(request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("16384-byte message limit"));

  request.set_resize_height(16);
  request.set_resize_width(16);
  const grpc::Status small = Extract(request, &response);
  EXPECT_TRUE(small.ok()) << small.error_message();
  EXPECT_THAT(Shape(response.patch_tokens()), ElementsAre(4, 64));

  // The figures stay at the image's size whatever the resize: 128x128 of
  // noise makes a heatmap PNG of more than 16 KiB.
  request.set_image(testing::NoiseJpeg(128, 128, 5));
  request.set_attention_maps(true);
  const grpc::Status figures = Extract(request, &response);
  EXPECT_EQ(figures.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(figures.error_message(),
              HasSubstr("are drawn at the image's own size: send a smaller "
                        "image or ask for none"));
  // Over the limit without them too: the resize is the advice.
  request.set_resize_height(64);
  request.set_resize_width(80);
  const grpc::Status both = Extract(request, &response);
  EXPECT_EQ(both.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(both.error_message(),
              HasSubstr("ask for a smaller resize or no attention"));
}

}  // namespace
}  // namespace transeg::server
