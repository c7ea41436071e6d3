#include "client/io/frame_source.h"

#include <fstream>
#include <vector>

#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"
#include "tests/testing/sample_data.h"

namespace transeg::client {
namespace {

TEST(FrameSourceTest, FolderIsSortedAndByteExact) {
  testing::ScopedTempDir dir;
  std::ofstream(dir.path() / "b.png") << "B";
  std::ofstream(dir.path() / "a.JPG") << "A";
  std::ofstream(dir.path() / "notes.txt") << "skip me";
  absl::StatusOr<std::unique_ptr<FrameSource>> source =
      OpenFrameSource(dir.path());
  ASSERT_TRUE(source.ok()) << source.status();
  EXPECT_EQ((*source)->size(), 2);
  SourceFrame frame;
  ASSERT_TRUE(*(*source)->Next(&frame));
  EXPECT_EQ(frame.index, 0);
  EXPECT_EQ(*(*source)->ReadEncoded(), "A");
  ASSERT_TRUE(*(*source)->Next(&frame));
  EXPECT_EQ(frame.index, 1);
  EXPECT_EQ(*(*source)->ReadEncoded(), "B");
  EXPECT_FALSE(*(*source)->Next(&frame));
}

TEST(FrameSourceTest, RejectsMissingEmptyAndNonVideo) {
  testing::ScopedTempDir dir;
  EXPECT_EQ(OpenFrameSource(dir.path() / "nope").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(OpenFrameSource(dir.path()).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::ofstream(dir.path() / "x.mp4") << "not a video";
  EXPECT_EQ(OpenFrameSource(dir.path() / "x.mp4").status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(FrameSourceTest, VideoFramesReencodeDeterministically) {
  testing::ScopedTempDir dir;
  const auto path = dir.path() / "clip.avi";
  cv::VideoWriter writer(path.string(),
                         cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10,
                         cv::Size(64, 48));
  if (!writer.isOpened())
    GTEST_SKIP() << "OpenCV has no MJPG writer in this build";
  for (int i = 0; i < 5; ++i)
    writer.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(i * 40, 0, 0)));
  writer.release();
  std::vector<std::string> first, second;
  for (auto* run : {&first, &second}) {
    absl::StatusOr<std::unique_ptr<FrameSource>> source = OpenFrameSource(path);
    ASSERT_TRUE(source.ok()) << source.status();
    SourceFrame frame;
    while (*(*source)->Next(&frame))
      run->push_back(Sha256Hex(*(*source)->ReadEncoded()));
  }
  EXPECT_EQ(first.size(), 5u);
  EXPECT_EQ(first, second);
}

}  // namespace
}  // namespace transeg::client
