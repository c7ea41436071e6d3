// The store + core half of Propagate (server/jobs/stored_propagation.h) on
// a real SQLite store: which keyframes a run starts from, and every way a
// stored sequence can refuse to be propagated.
#include "server/jobs/stored_propagation.h"

#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/server/small_store.h"
#include "tests/testing/test_images.h"

namespace transeg::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

class StoredPropagationTest : public SmallStoreTest {
 protected:
  void Annotate(int64_t index, const std::string& ontology, int id = 1) {
    store::MaskUpload mask;
    mask.sequence_id = "s";
    mask.index = index;
    mask.png = testing::GreyPng(8, 6, id);
    mask.ontology = ontology;
    mask.author = "test";
    ASSERT_TRUE(store_->PutMask(mask).ok());
  }

  absl::StatusOr<StoredKeyframes> Resolve(std::vector<int64_t> requested) {
    absl::StatusOr<std::vector<store::FrameRecord>> records =
        store_->ListFrames("s", 0, 100);
    EXPECT_TRUE(records.ok()) << records.status();
    return ResolveKeyframes(*store_, "s", *records, std::move(requested));
  }
};

TEST_F(StoredPropagationTest, KeyframesAreTheAnnotatedFramesOrTheRequested) {
  Annotate(3, "davis");
  Annotate(0, "davis");
  absl::StatusOr<StoredKeyframes> all = Resolve({});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->ontology_name, "davis");
  ASSERT_NE(all->ontology, nullptr);
  std::vector<int> positions;
  for (const propagation::KeyframeLabels& k : all->labels) {
    positions.push_back(k.position);
    EXPECT_EQ(k.labels.size(), cv::Size(8, 6));
    EXPECT_EQ(k.labels.at<uint8_t>(0, 0), 1);
  }
  EXPECT_THAT(positions, ElementsAre(0, 3));
  EXPECT_EQ(all->labels[1].name, "s/3 (annotation)");
  // Requested keyframes are sorted and deduplicated.
  absl::StatusOr<StoredKeyframes> some = Resolve({3, 3});
  ASSERT_TRUE(some.ok()) << some.status();
  ASSERT_EQ(some->labels.size(), 1u);
  EXPECT_EQ(some->labels[0].position, 3);
}

TEST_F(StoredPropagationTest, RefusalsNameTheFrameAndTheReason) {
  absl::StatusOr<StoredKeyframes> none = Resolve({});
  EXPECT_EQ(none.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(none.status().message()),
              HasSubstr("sequence s has no annotation masks"));
  Annotate(0, "davis");
  Annotate(2, "rellis");
  absl::StatusOr<StoredKeyframes> outside = Resolve({0, 9});
  EXPECT_EQ(outside.status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(std::string(outside.status().message()),
              HasSubstr("keyframe s/9 is not a stored frame"));
  absl::StatusOr<StoredKeyframes> bare = Resolve({1});
  EXPECT_EQ(bare.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(bare.status().message()),
              HasSubstr("keyframe s/1 has no annotation mask"));
  absl::StatusOr<StoredKeyframes> mixed = Resolve({});
  EXPECT_EQ(mixed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(mixed.status().message()),
              HasSubstr("s/0 \"davis\", s/2 \"rellis\""));
}

TEST_F(StoredPropagationTest, StoredFramesDecodeAndAreNamed) {
  absl::StatusOr<std::vector<store::FrameRecord>> records =
      store_->ListFrames("s", 0, 100);
  ASSERT_TRUE(records.ok());
  const StoredFrames frames(store_.get(), *records);
  ASSERT_EQ(frames.size(), 5);
  EXPECT_EQ(frames.Name(2), "s/2");
  absl::StatusOr<cv::Mat> bgr = frames.Read(2);
  ASSERT_TRUE(bgr.ok()) << bgr.status();
  EXPECT_EQ(bgr->size(), cv::Size(8, 6));
}

}  // namespace
}  // namespace transeg::server
