#include "core/store/store_copy.h"

#include <memory>
#include <string>
#include <vector>

#include "core/store/sqlite_store.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::store {
namespace {

std::unique_ptr<Store> Open(const std::filesystem::path& dir) {
  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenSqliteStore({.data_dir = dir});
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? std::move(*store) : nullptr;
}

FrameUpload Frame(const std::string& sequence, int64_t index) {
  FrameUpload f;
  f.sequence_id = sequence;
  f.index = index;
  f.capture_time_ns = 5000 + index;
  f.camera_id = "front";
  f.robot_id = "husky-2";
  f.encoded = testing::NoisePng(32, 24, 100 * index + sequence.size());
  return f;
}

// A store with two sequences: frames (one with intrinsics), masks of all
// three kinds, and picks of two rounds.
void Fill(Store& store) {
  for (int64_t i : {0, 1, 2, 7}) {
    FrameUpload f = Frame("creek", i);
    if (i == 0) f.intrinsics = CameraIntrinsics{500, 501, 16, 12};
    ASSERT_TRUE(store.PutFrame(f).ok());
  }
  ASSERT_TRUE(store.PutFrame(Frame("trail", 3)).ok());
  const MaskKind kinds[] = {MaskKind::kAnnotation, MaskKind::kGroundTruth,
                            MaskKind::kPrediction};
  for (int k = 0; k < 3; ++k) {
    MaskUpload m;
    m.sequence_id = "creek";
    m.index = k;
    m.kind = kinds[k];
    m.png = testing::GreyPng(32, 24, k + 1);
    m.ontology = "rugd";
    m.author = "annotator-" + std::to_string(k);
    m.confidence = kinds[k] == MaskKind::kPrediction ? 0.75 : 0;
    ASSERT_TRUE(store.PutMask(m).ok());
  }
  PickRecord p0{.sequence_id = "creek",
                .index = 0,
                .round = 0,
                .rank = 0,
                .diversity = 1.5,
                .strategy = "diversity",
                .batch = {0, 2}};
  PickRecord p1{.sequence_id = "creek",
                .index = 7,
                .round = 1,
                .rank = 0,
                .diversity = 0.5,
                .uncertainty = 0.25,
                .score = 250.5,
                .strategy = "diversity+uncertainty",
                .batch = {7, 8}};
  ASSERT_TRUE(store.PutPicks(0, {"creek"}, {p0}).ok());
  ASSERT_TRUE(store.PutPicks(1, {"creek"}, {p1}).ok());
}

void ExpectSameContent(const Store& a, const Store& b) {
  absl::StatusOr<std::vector<SequenceInfo>> sa = a.ListSequences();
  absl::StatusOr<std::vector<SequenceInfo>> sb = b.ListSequences();
  ASSERT_TRUE(sa.ok() && sb.ok());
  ASSERT_EQ(sa->size(), sb->size());
  for (size_t s = 0; s < sa->size(); ++s) {
    const SequenceInfo& x = (*sa)[s];
    const SequenceInfo& y = (*sb)[s];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.frame_count, y.frame_count);
    EXPECT_EQ(x.stored_ranges, y.stored_ranges);
    EXPECT_EQ(x.total_bytes, y.total_bytes);
    EXPECT_EQ(x.intrinsics, y.intrinsics);
    auto fx = a.ListFrames(x.id, 0, 1000);
    auto fy = b.ListFrames(y.id, 0, 1000);
    ASSERT_TRUE(fx.ok() && fy.ok());
    ASSERT_EQ(fx->size(), fy->size());
    for (size_t i = 0; i < fx->size(); ++i) {
      EXPECT_EQ((*fx)[i].sha256, (*fy)[i].sha256);
      EXPECT_EQ((*fx)[i].capture_time_ns, (*fy)[i].capture_time_ns);
      EXPECT_EQ((*fx)[i].camera_id, (*fy)[i].camera_id);
      EXPECT_EQ((*fx)[i].robot_id, (*fy)[i].robot_id);
      EXPECT_EQ(*b.ReadFrame(y.id, (*fy)[i].index),
                *a.ReadFrame(x.id, (*fx)[i].index));
    }
    for (MaskKind kind : {MaskKind::kAnnotation, MaskKind::kGroundTruth,
                          MaskKind::kPrediction}) {
      auto mx = a.ListMasks(x.id, kind);
      auto my = b.ListMasks(y.id, kind);
      ASSERT_TRUE(mx.ok() && my.ok());
      ASSERT_EQ(mx->size(), my->size());
      for (size_t i = 0; i < mx->size(); ++i) {
        EXPECT_EQ((*mx)[i].sha256, (*my)[i].sha256);
        EXPECT_EQ((*mx)[i].ontology, (*my)[i].ontology);
        EXPECT_EQ((*mx)[i].author, (*my)[i].author);
        EXPECT_EQ((*mx)[i].confidence, (*my)[i].confidence);
      }
    }
    auto px = a.ListPicks(x.id);
    auto py = b.ListPicks(y.id);
    ASSERT_TRUE(px.ok() && py.ok());
    ASSERT_EQ(px->size(), py->size());
    for (size_t i = 0; i < px->size(); ++i) {
      EXPECT_EQ((*px)[i].index, (*py)[i].index);
      EXPECT_EQ((*px)[i].round, (*py)[i].round);
      EXPECT_EQ((*px)[i].score, (*py)[i].score);
      EXPECT_EQ((*px)[i].strategy, (*py)[i].strategy);
      EXPECT_EQ((*px)[i].batch, (*py)[i].batch);
    }
  }
}

TEST(StoreCopyTest, CopiesEverythingAndARerunIsANoOp) {
  testing::ScopedTempDir dir;
  std::unique_ptr<Store> from = Open(dir.path() / "from");
  std::unique_ptr<Store> to = Open(dir.path() / "to");
  ASSERT_TRUE(from && to);
  Fill(*from);
  std::vector<std::string> reported;
  absl::StatusOr<StoreCopyCounts> counts = CopyStore(
      *from, *to, [&](const std::string& sequence, const StoreCopyCounts&) {
        reported.push_back(sequence);
      });
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ(counts->sequences, 2);
  EXPECT_EQ(counts->frames_copied, 5);
  EXPECT_EQ(counts->frames_skipped, 0);
  EXPECT_EQ(counts->masks_copied, 3);
  EXPECT_EQ(counts->picks, 2);
  EXPECT_EQ(reported, (std::vector<std::string>{"creek", "trail"}));
  ExpectSameContent(*from, *to);

  absl::StatusOr<StoreCopyCounts> again = CopyStore(*from, *to, nullptr);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->frames_copied, 0);
  EXPECT_EQ(again->frames_skipped, 5);
  EXPECT_EQ(again->masks_copied, 0);
  EXPECT_EQ(again->masks_skipped, 3);
  EXPECT_EQ(again->bytes_copied, 0);
  ExpectSameContent(*from, *to);
}

// An interrupted copy (here: the destination holds part of it) is
// finished by running it again.
TEST(StoreCopyTest, ResumesAPartialCopy) {
  testing::ScopedTempDir dir;
  std::unique_ptr<Store> from = Open(dir.path() / "from");
  std::unique_ptr<Store> to = Open(dir.path() / "to");
  ASSERT_TRUE(from && to);
  Fill(*from);
  ASSERT_TRUE(to->PutFrame(Frame("creek", 1)).ok());
  absl::StatusOr<StoreCopyCounts> counts = CopyStore(*from, *to, nullptr);
  ASSERT_TRUE(counts.ok()) << counts.status();
  EXPECT_EQ(counts->frames_copied, 4);
  EXPECT_EQ(counts->frames_skipped, 1);
  ExpectSameContent(*from, *to);
}

TEST(StoreCopyTest, ConflictingDestinationIsRefusedNamingTheFrame) {
  testing::ScopedTempDir dir;
  std::unique_ptr<Store> from = Open(dir.path() / "from");
  std::unique_ptr<Store> to = Open(dir.path() / "to");
  ASSERT_TRUE(from && to);
  Fill(*from);
  FrameUpload other = Frame("creek", 2);
  other.encoded = testing::NoisePng(32, 24, 999);
  ASSERT_TRUE(to->PutFrame(other).ok());
  absl::StatusOr<StoreCopyCounts> counts = CopyStore(*from, *to, nullptr);
  EXPECT_EQ(counts.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_NE(counts.status().message().find("creek/2"), std::string::npos)
      << counts.status();
  EXPECT_EQ(*to->ReadFrame("creek", 2), other.encoded);
}

}  // namespace
}  // namespace transeg::store
