// File: tests/core/sde/depth_network_test.cc
//
// The tiny monodepth2-shaped fixture (tests/testdata/sde, made by
// export_tiny_monodepth.py with PyTorch) through OpenCV DNN, compared with
// the outputs PyTorch recorded for the same input image.
#include "core/sde/depth_network.h"

#include <cmath>
#include <fstream>

#include "core/io/image.h"
#include "core/io/npy.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"

namespace transeg::sde {
namespace {

using ::testing::HasSubstr;

const std::filesystem::path kDir = "tests/testdata/sde";

TEST(DepthNetworkTest, MatchesPyTorchOnTheFixture) {
  auto net = DepthNetwork::Load(kDir / "tiny_monodepth.json");
  ASSERT_TRUE(net.ok()) << net.status();
  auto image = io::ReadImageFile(kDir / "tiny_monodepth_input.png");
  ASSERT_TRUE(image.ok()) << image.status();
  auto out = (*net)->Run(*image);
  ASSERT_TRUE(out.ok()) << out.status();

  auto want_f = io::ReadNpy(kDir / "tiny_monodepth_features.npy");
  auto want_d = io::ReadNpy(kDir / "tiny_monodepth_disp.npy");
  ASSERT_TRUE(want_f.ok() && want_d.ok());
  ASSERT_EQ(want_f->shape,
            (std::vector<int64_t>{out->channels, out->height, out->width}));
  ASSERT_EQ(want_d->shape,
            (std::vector<int64_t>{out->disparity.rows, out->disparity.cols}));
  // float32 convolutions in a different order: 1e-4 absolute on values of
  // order 1 (features) and in (0, 1) (sigmoid disparity).
  double max_f = 0.0;
  for (size_t i = 0; i < out->features.size(); ++i) {
    max_f =
        std::max(max_f, std::abs(double{out->features[i]} - want_f->values[i]));
  }
  EXPECT_LT(max_f, 1e-4);
  double max_d = 0.0;
  for (int y = 0; y < out->disparity.rows; ++y) {
    for (int x = 0; x < out->disparity.cols; ++x) {
      max_d = std::max(max_d,
                       std::abs(double{out->disparity.at<float>(y, x)} -
                                want_d->values[y * out->disparity.cols + x]));
    }
  }
  EXPECT_LT(max_d, 1e-4);
  // The check is not vacuous: the outputs vary over the image.
  double lo = 1e9, hi = -1e9;
  for (float v : out->features)
    lo = std::min<double>(lo, v), hi = std::max<double>(hi, v);
  EXPECT_GT(hi - lo, 0.1);
}

TEST(DepthNetworkTest, PoolFeaturesFollowsAdaptiveAvgPool) {
  DepthOutput o;
  o.channels = 2;
  o.height = 3;
  o.width = 5;
  for (int i = 0; i < 30; ++i) o.features.push_back(static_cast<float>(i));
  // 3x5 -> 2x2: rows [0,2) and [1,3); cols [0,3) and [2,5) (overlapping bins).
  auto pooled = PoolFeatures(o, 2, 2);
  ASSERT_TRUE(pooled.ok());
  ASSERT_EQ(pooled->size(), 8u);
  EXPECT_FLOAT_EQ((*pooled)[0], (0 + 1 + 2 + 5 + 6 + 7) / 6.0f);
  EXPECT_FLOAT_EQ((*pooled)[3], (7 + 8 + 9 + 12 + 13 + 14) / 6.0f);
  EXPECT_FLOAT_EQ((*pooled)[4], (*pooled)[0] + 15.0f);  // Channel 1.
  EXPECT_EQ(PoolFeatures(o, 4, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(DepthNetworkTest, BadFilesAreClearErrors) {
  testing::ScopedTempDir tmp;
  // Missing config, missing ONNX.
  EXPECT_EQ(DepthNetwork::Load(tmp.path() / "none.json").status().code(),
            absl::StatusCode::kNotFound);
  auto config = DepthNetworkConfig::FromJsonFile(kDir / "tiny_monodepth.json");
  ASSERT_TRUE(config.ok()) << config.status();
  DepthNetworkConfig missing = *config;
  missing.onnx = tmp.path() / "absent.onnx";
  EXPECT_EQ(DepthNetwork::Create(missing).status().code(),
            absl::StatusCode::kNotFound);
  // Garbage ONNX.
  const auto junk = tmp.path() / "junk.onnx";
  std::ofstream(junk) << "this is not a protobuf";
  DepthNetworkConfig bad = *config;
  bad.onnx = junk;
  auto unreadable = DepthNetwork::Create(bad);
  EXPECT_EQ(unreadable.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unreadable.status().message(), HasSubstr("junk.onnx"));
  // A name the graph does not have.
  DepthNetworkConfig renamed = *config;
  renamed.feature_output = "upconv_3_1";
  auto no_output = DepthNetwork::Create(renamed);
  EXPECT_EQ(no_output.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(no_output.status().message(),
              HasSubstr("no output named 'upconv_3_1'"));
  // A bad config value.
  const auto cfg = tmp.path() / "c.json";
  std::ofstream(cfg) << R"({"onnx": "x.onnx", "std": [1, 0, 1]})";
  EXPECT_THAT(DepthNetworkConfig::FromJsonFile(cfg).status().message(),
              HasSubstr("std"));
  std::ofstream(cfg) << R"({"input_width": 3})";
  EXPECT_EQ(DepthNetworkConfig::FromJsonFile(cfg).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A bad image.
  auto net = DepthNetwork::Create(*config);
  ASSERT_TRUE(net.ok());
  EXPECT_EQ((*net)->Run(cv::Mat()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::sde
