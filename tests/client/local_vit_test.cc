// File: tests/client/local_vit_test.cc
//
// The bodies of `transeg features` and `transeg attention`
// (client/commands/local_vit.h): the files they write from a weight file
// and an image file, the --resize argument, errors naming the file. What
// the files hold is tested in tests/core/vit.
#include "client/commands/local_vit.h"

#include <filesystem>
#include <string>

#include "core/io/npy.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "tests/core/vit/deterministic_weights.h"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

constexpr char kModel[] = "tests/testdata/vit/mini_state_dict.pth";

TEST(LocalVitTest, ResizeArgument) {
  vit::FeaturesOptions options;
  EXPECT_TRUE(ParseResizeArgument("48x40", &options).ok());
  EXPECT_EQ(options.resize_height, 48);
  EXPECT_EQ(options.resize_width, 40);
  for (const char* bad : {"", "48", "48x", "x40", "-8x8", "8x8x8", "axb"}) {
    vit::FeaturesOptions o;
    EXPECT_EQ(ParseResizeArgument(bad, &o).code(),
              absl::StatusCode::kInvalidArgument)
        << bad;
  }
}

TEST(LocalVitTest, FeaturesAndAttentionWriteTheirFiles) {
  transeg::testing::ScopedTempDir dir;
  const cv::Mat image = vit::testing::DeterministicImageBgr(104, 64, 80);
  ASSERT_TRUE(cv::imwrite((dir.path() / "frame.png").string(), image));
  vit::FeaturesOptions features;
  features.attention = true;
  const std::filesystem::path out = dir.path() / "out" / "nested";
  absl::Status status =
      RunFeaturesCommand(kModel, dir.path() / "frame.png", out, features);
  ASSERT_TRUE(status.ok()) << status;
  for (const char* name : {"patch_tokens", "cls_token", "attention"}) {
    EXPECT_TRUE(io::ReadNpy(out / (std::string(name) + ".npy")).ok()) << name;
  }
  status = RunAttentionCommand(kModel, dir.path() / "frame.png",
                               dir.path() / "maps", {});
  ASSERT_TRUE(status.ok()) << status;
  auto cls = io::ReadNpy(dir.path() / "maps" / "cls_attention.npy");
  ASSERT_TRUE(cls.ok()) << cls.status();
  EXPECT_EQ(cls->shape, (std::vector<int64_t>{2, 8, 10}));  // 1 head + mean
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "maps" / "mean_mask.png"));
}

TEST(LocalVitTest, ErrorsNameTheFile) {
  transeg::testing::ScopedTempDir dir;
  absl::Status status =
      RunFeaturesCommand(kModel, dir.path() / "missing.png", dir.path(), {});
  EXPECT_FALSE(status.ok());
  EXPECT_NE(std::string(status.message()).find("missing.png"),
            std::string::npos);
  status = RunFeaturesCommand(dir.path() / "nope.pth",
                              dir.path() / "missing.png", dir.path(), {});
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  status =
      RunAttentionCommand(kModel, dir.path() / "missing.png", dir.path(), {});
  EXPECT_NE(std::string(status.message()).find("missing.png"),
            std::string::npos);
}

}  // namespace
}  // namespace transeg::client
