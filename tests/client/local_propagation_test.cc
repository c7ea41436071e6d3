// File: tests/client/local_propagation_test.cc
//
// `transeg propagate --frames`'s body (client/commands/local_propagation.h)
// on synthetic and DAVIS folders.
#include "client/commands/local_propagation.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/str_format.h"
#include "core/data/label_png.h"
#include "core/data/ontology.h"
#include "core/data/synthetic.h"
#include "core/eval/score.h"
#include "core/features/builtin_feature_extractor.h"
#include "core/features/feature_extractor.h"
#include "core/propagation/sequence_propagation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

namespace fs = std::filesystem;
using propagation::DavisFeatures;
using propagation::DefaultPropagationMethod;
using propagation::PropagationMethod;
using propagation::PropagationMethodName;
using propagation::PropagationMode;
using ::testing::AllOf;
using ::testing::HasSubstr;

// A small synthetic off-road sequence: frames/NNNNN.png, masks/NNNNN.png
// (RELLIS-3D ids) for every frame.
class PropagateFolderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data::SyntheticOptions options;
    options.num_frames = 6;
    options.width = 96;
    options.height = 64;
    options.difficulty = 0.2;
    auto seq = data::SyntheticSequence::Create(options);
    ASSERT_TRUE(seq.ok());
    fs::create_directories(frames_);
    fs::create_directories(masks_);
    for (int t = 0; t < options.num_frames; ++t) {
      auto frame = seq->Frame(t);
      ASSERT_TRUE(frame.ok());
      const std::string stem = absl::StrFormat("%05d", t);
      ASSERT_TRUE(
          cv::imwrite((frames_ / (stem + ".png")).string(), frame->image));
      ASSERT_TRUE(data::WriteIndexedPng(masks_ / (stem + ".png"), frame->labels,
                                        data::Ontology::Rellis3d().Palette())
                      .ok());
    }
    auto extractor = features::BuiltinFeatureExtractor::Create();
    ASSERT_TRUE(extractor.ok());
    extractor_ = std::move(*extractor);
    options_.ontology = "rellis";
    options_.short_side = 64;
  }

  absl::StatusOr<PropagateFolderResult> Run() {
    return PropagateFolder(frames_, masks_, out_, *extractor_, options_);
  }

  transeg::testing::ScopedTempDir tmp_;
  const fs::path frames_ = tmp_.path() / "frames";
  const fs::path masks_ = tmp_.path() / "masks";
  const fs::path out_ = tmp_.path() / "out";
  std::unique_ptr<features::FeatureExtractor> extractor_;
  PropagateFolderOptions options_;
};

TEST_F(PropagateFolderTest, WritesEveryFrameAtOriginalSize) {
  for (PropagationMode mode :
       {PropagationMode::kForward, PropagationMode::kBidirectional}) {
    options_.mode = mode;
    options_.keyframes = {1, 4};
    auto result = Run();
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_EQ(result->outputs.size(), 6u);
    EXPECT_EQ(result->keyframes, (std::vector<int>{1, 4}));
    for (int t = 0; t < 6; ++t) {
      EXPECT_EQ(result->outputs[t].filename().string(),
                absl::StrFormat("%05d.png", t));
      auto ids = data::ReadIndexedPng(result->outputs[t]);
      ASSERT_TRUE(ids.ok()) << ids.status();
      EXPECT_EQ(ids->ids.size(), cv::Size(96, 64));
      auto mask = data::ReadIndexedPng(masks_ / absl::StrFormat("%05d.png", t));
      ASSERT_TRUE(mask.ok());
      const double agree = 1.0 - cv::countNonZero(ids->ids != mask->ids) /
                                     double(mask->ids.total());
      if (t == 1 || t == 4) {
        EXPECT_EQ(agree, 1.0) << "a keyframe's output is its annotation";
        EXPECT_EQ(result->confidence[t], 1.0f);
      } else {
        // Only classes of some keyframe appear.
        for (int y = 0; y < 64; ++y) {
          for (int x = 0; x < 96; ++x) {
            const int v = ids->ids.at<uint8_t>(y, x);
            ASSERT_TRUE(std::count(result->class_ids.begin(),
                                   result->class_ids.end(), v))
                << v;
          }
        }
        EXPECT_GT(agree, 0.6) << t;
        EXPECT_GT(result->confidence[t], 0.0f);
      }
    }
  }
}

TEST_F(PropagateFolderTest, Dinov2ModelFilesOfBothNamings) {
  // `propagate --model` with DINOv2 files: the hub .pth without registers
  // and Hugging Face safetensors with them (2-block D=64 test models).
  options_.keyframes = {0};
  for (const char* file : {"tests/testdata/vit/mini2_hub.pth",
                           "tests/testdata/vit/mini2_reg_hf.safetensors"}) {
    auto extractor = features::CreateFeatureExtractor(file);
    ASSERT_TRUE(extractor.ok()) << extractor.status();
    EXPECT_EQ((*extractor)->patch_size(), 14);
    // The DAVIS resize follows the patch: 480x854 -> 476x826, a 34x59 grid
    // covering it all.
    auto map = DavisFeatures(**extractor, cv::Mat(480, 854, CV_8UC3), 480);
    ASSERT_TRUE(map.ok()) << map.status();
    EXPECT_EQ(map->grid_h * map->patch_size, 476);
    EXPECT_EQ(map->grid_w * map->patch_size, 826);
    auto result = PropagateFolder(frames_, masks_, out_, **extractor, options_);
    ASSERT_TRUE(result.ok()) << file << ": " << result.status();
    ASSERT_EQ(result->outputs.size(), 6u);
    for (const fs::path& output : result->outputs) {
      auto ids = data::ReadIndexedPng(output);
      ASSERT_TRUE(ids.ok()) << ids.status();
      EXPECT_EQ(ids->ids.size(), cv::Size(96, 64));
    }
    EXPECT_EQ(result->confidence[0], 1.0f);
  }
}

TEST_F(PropagateFolderTest, MaskSizeDiffersFromFrame) {
  cv::Mat small(32, 48, CV_8UC1, cv::Scalar(3));
  ASSERT_TRUE(data::WriteIndexedPng(masks_ / "00000.png", small, {}).ok());
  auto result = Run();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(
      result.status().message(),
      AllOf(HasSubstr("00000.png"), HasSubstr("48x32"), HasSubstr("96x64")));
}

TEST_F(PropagateFolderTest, IdOutsideTheOntology) {
  // 2 is no RELLIS-3D raw class.
  cv::Mat bad(64, 96, CV_8UC1, cv::Scalar(3));
  bad.at<uint8_t>(10, 10) = 2;
  ASSERT_TRUE(data::WriteIndexedPng(masks_ / "00000.png", bad, {}).ok());
  auto result = Run();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(result.status().message(), HasSubstr("00000.png"));
}

TEST_F(PropagateFolderTest, KeyframeOutsideTheSequence) {
  options_.keyframes = {0, 6};
  auto result = Run();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(result.status().message(),
              AllOf(HasSubstr("keyframe 6"), HasSubstr("6 frames")));
}

TEST_F(PropagateFolderTest, MissingMaskFile) {
  fs::remove(masks_ / "00003.png");
  options_.keyframes = {0, 3};
  auto result = Run();
  EXPECT_EQ(result.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(result.status().message(),
              AllOf(HasSubstr("00003.png"), HasSubstr("keyframe 3")));
  // Masks of non-keyframes are not needed.
  options_.keyframes = {0};
  EXPECT_TRUE(Run().ok());
}

TEST_F(PropagateFolderTest, MissingFoldersAndBadOptions) {
  EXPECT_EQ(PropagateFolder(frames_, tmp_.path() / "none", out_, *extractor_,
                            options_)
                .status()
                .code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(
      PropagateFolder(tmp_.path() / "none", masks_, out_, *extractor_, options_)
          .status()
          .code(),
      absl::StatusCode::kNotFound);
  options_.propagation.topk = 0;
  EXPECT_EQ(Run().status().code(), absl::StatusCode::kInvalidArgument);
}

// Real video: the first 12 frames of DAVIS blackswan at short side 240 with
// the builtin extractor, scored with core/eval (the full-resolution table is
// in docs/benchmarks.md, from tests/bench/propagation_bench --jf_table).
TEST(PropagateFolderDavisTest, BlackswanPrefixIsSegmented) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  transeg::testing::ScopedTempDir tmp;
  const fs::path root = data / "davis2016";
  const fs::path frames = tmp.path() / "frames", gt = tmp.path() / "gt";
  fs::create_directories(frames);
  fs::create_directories(gt);
  for (int t = 0; t < 12; ++t) {
    const std::string stem = absl::StrFormat("%05d", t);
    fs::copy_file(root / "JPEGImages/480p/blackswan" / (stem + ".jpg"),
                  frames / (stem + ".jpg"));
    fs::copy_file(root / "Annotations/480p/blackswan" / (stem + ".png"),
                  gt / (stem + ".png"));
  }
  auto extractor = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  PropagateFolderOptions options;
  options.short_side = 240;
  options.propagation.num_threads = 2;
  auto result =
      PropagateFolder(frames, gt, tmp.path() / "out", **extractor, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->class_ids, (std::vector<int>{0, 1}));
  auto report = eval::ScoreVideoObjects(tmp.path() / "out", gt, {});
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_GT(report->summary.j_and_f, 0.8);
}

// Real video, issue 19: DAVIS car-shadow (40 frames, a fast car and its
// shadow, the builtin extractor's worst sample clip) at short side 240 from
// frame 0 alone. The flow-guided method must beat DINO's by a clear margin
// (measured J&F 0.640 against 0.668 at 53820c3; it prints both), keep the
// keyframe's classes only, and the builtin extractor must default to it.
TEST(PropagateFolderDavisTest, FlowGuidedBeatsDinoOnCarShadow) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  transeg::testing::ScopedTempDir tmp;
  const fs::path frames = data / "davis2016/JPEGImages/480p/car-shadow";
  const fs::path gt = data / "davis2016/Annotations/480p/car-shadow";
  auto extractor = features::BuiltinFeatureExtractor::Create();
  ASSERT_TRUE(extractor.ok());
  EXPECT_EQ(DefaultPropagationMethod(**extractor),
            PropagationMethod::kFlowGuided);
  double jf[2] = {0, 0};
  for (PropagationMethod method :
       {PropagationMethod::kDino, PropagationMethod::kFlowGuided}) {
    PropagateFolderOptions options;
    options.short_side = 240;
    options.propagation.num_threads = 2;
    options.method = method;
    const fs::path out = tmp.path() / PropagationMethodName(method);
    auto result = PropagateFolder(frames, gt, out, **extractor, options);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_EQ(result->class_ids, (std::vector<int>{0, 1}));
    auto report = eval::ScoreVideoObjects(out, gt, {});
    ASSERT_TRUE(report.ok()) << report.status();
    jf[method == PropagationMethod::kFlowGuided] = report->summary.j_and_f;
  }
  std::printf("car-shadow J&F at 240: dino %.4f, flow %.4f\n", jf[0], jf[1]);
  EXPECT_GT(jf[1], jf[0] + 0.02);
}

}  // namespace
}  // namespace transeg::client
