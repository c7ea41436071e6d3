#include "core/store/sqlite_store.h"

#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/store/blob_store.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::store {
namespace {

// A deterministic PNG of `width` x `height` whose pixels depend on `seed`.
std::string MakePng(int seed, int width = 32, int height = 24) {
  return testing::NoisePng(width, height, seed);
}

FrameUpload Frame(const std::string& sequence, int64_t index,
                  std::string bytes) {
  FrameUpload f;
  f.sequence_id = sequence;
  f.index = index;
  f.capture_time_ns = 1000 + index;
  f.camera_id = "front";
  f.encoded = std::move(bytes);
  return f;
}

class SqliteStoreTest : public ::testing::Test {
 protected:
  void SetUp() override { Reopen(); }
  void Reopen() {
    store_.reset();
    auto opened = OpenSqliteStore({.data_dir = dir_.path()});
    ASSERT_TRUE(opened.ok()) << opened.status();
    store_ = std::move(*opened);
  }
  testing::ScopedTempDir dir_;
  std::unique_ptr<Store> store_;
};

TEST_F(SqliteStoreTest, StoresAndReadsFrames) {
  for (int i : {0, 1, 2, 5}) {
    absl::StatusOr<PutOutcome> put =
        store_->PutFrame(Frame("seq", i, MakePng(i)));
    ASSERT_TRUE(put.ok()) << put.status();
    EXPECT_EQ(*put, PutOutcome::kStored);
  }
  absl::StatusOr<SequenceInfo> info = store_->GetSequence("seq");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, 4);
  EXPECT_EQ(info->width, 32);
  EXPECT_EQ(info->height, 24);
  EXPECT_EQ(info->stored_ranges, (std::vector<IndexRange>{{0, 3}, {5, 6}}));
  EXPECT_GT(info->total_bytes, 0);
  EXPECT_EQ(*store_->ReadFrame("seq", 5), MakePng(5));

  absl::StatusOr<std::vector<FrameRecord>> records =
      store_->ListFrames("seq", 1, 6);
  ASSERT_TRUE(records.ok());
  ASSERT_EQ(records->size(), 3u);
  EXPECT_EQ((*records)[0].index, 1);
  EXPECT_EQ((*records)[2].index, 5);
  EXPECT_EQ((*records)[2].format, "png");
  EXPECT_EQ((*records)[2].camera_id, "front");
  EXPECT_EQ((*records)[2].capture_time_ns, 1005);
  EXPECT_EQ((*records)[2].sha256, Sha256Hex(MakePng(5)));
}

TEST_F(SqliteStoreTest, ResendingSameBytesIsNoOpDifferentBytesIsAlreadyExists) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 3, MakePng(3))).ok());
  absl::StatusOr<PutOutcome> again =
      store_->PutFrame(Frame("seq", 3, MakePng(3)));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, PutOutcome::kAlreadyPresent);
  absl::StatusOr<PutOutcome> other =
      store_->PutFrame(Frame("seq", 3, MakePng(4)));
  EXPECT_EQ(other.status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_NE(other.status().message().find("seq/3"), absl::string_view::npos);
  EXPECT_EQ(*store_->ReadFrame("seq", 3), MakePng(3));
}

TEST_F(SqliteStoreTest, RejectsBadFramesNamingThem) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  struct Case {
    FrameUpload frame;
    absl::StatusCode code;
    const char* why;
  };
  std::string jpeg_prefix = MakePng(1).substr(0, 30);
  const Case cases[] = {
      {Frame("seq", -1, MakePng(1)), absl::StatusCode::kInvalidArgument,
       "negative index"},
      {Frame("seq", 1, ""), absl::StatusCode::kInvalidArgument, "empty"},
      {Frame("seq", 1, "not an image"), absl::StatusCode::kInvalidArgument,
       "undecodable"},
      {Frame("seq", 1, jpeg_prefix), absl::StatusCode::kInvalidArgument,
       "truncated"},
      {Frame("seq", 1, MakePng(1, 33, 24)), absl::StatusCode::kInvalidArgument,
       "other size"},
      {Frame("bad id!", 1, MakePng(1)), absl::StatusCode::kInvalidArgument,
       "bad id"},
      {Frame("", 1, MakePng(1)), absl::StatusCode::kInvalidArgument,
       "empty id"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<PutOutcome> put = store_->PutFrame(c.frame);
    EXPECT_EQ(put.status().code(), c.code) << c.why << ": " << put.status();
    EXPECT_NE(put.status().message().find(absl::StrCat("/", c.frame.index)),
              absl::string_view::npos)
        << c.why << ": message does not name the frame: " << put.status();
  }
  EXPECT_EQ(store_->GetSequence("seq")->frame_count, 1);
}

TEST_F(SqliteStoreTest, OversizedFrameIsResourceExhausted) {
  store_.reset();
  auto small =
      OpenSqliteStore({.data_dir = dir_.path(), .max_frame_bytes = 100});
  ASSERT_TRUE(small.ok());
  EXPECT_EQ((*small)->PutFrame(Frame("seq", 0, MakePng(0))).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST_F(SqliteStoreTest, SurvivesReopen) {
  for (int i = 0; i < 10; ++i)
    ASSERT_TRUE(store_->PutFrame(Frame("a", i, MakePng(i))).ok());
  ASSERT_TRUE(store_->PutFrame(Frame("b", 7, MakePng(70, 16, 16))).ok());
  Reopen();
  absl::StatusOr<std::vector<SequenceInfo>> all = store_->ListSequences();
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, "a");
  EXPECT_EQ((*all)[0].frame_count, 10);
  EXPECT_EQ((*all)[1].id, "b");
  EXPECT_EQ((*all)[1].width, 16);
  for (int i = 0; i < 10; ++i)
    EXPECT_EQ(*store_->ReadFrame("a", i), MakePng(i));
}

TEST_F(SqliteStoreTest, UnknownSequenceAndFrameAreNotFound) {
  EXPECT_EQ(store_->GetSequence("nope").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->ListFrames("nope", 0, 10).status().code(),
            absl::StatusCode::kNotFound);
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  EXPECT_EQ(store_->ReadFrame("seq", 1).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(SqliteStoreTest, CorruptBlobIsDataLossOnRead) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  const std::string digest = Sha256Hex(MakePng(0));
  const auto path =
      dir_.path() / "blobs" / digest.substr(0, 2) / digest.substr(2);
  std::ofstream(path, std::ios::binary | std::ios::trunc) << "x";
  EXPECT_EQ(store_->ReadFrame("seq", 0).status().code(),
            absl::StatusCode::kDataLoss);
}

TEST_F(SqliteStoreTest, StoresRealDavisJpegs) {
  TRANSEG_REQUIRE_SAMPLE_DATA(data);
  const auto dir = data / "davis2016/JPEGImages/480p/blackswan";
  for (int i = 0; i < 3; ++i) {
    std::ifstream in(dir / absl::StrFormat("%05d.jpg", i), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    absl::StatusOr<PutOutcome> put =
        store_->PutFrame(Frame("blackswan", i, bytes));
    ASSERT_TRUE(put.ok()) << put.status();
  }
  absl::StatusOr<std::vector<FrameRecord>> records =
      store_->ListFrames("blackswan", 0, 3);
  ASSERT_TRUE(records.ok());
  EXPECT_EQ((*records)[0].format, "jpeg");
  EXPECT_EQ((*records)[0].width, 854);
  EXPECT_EQ((*records)[0].height, 480);
}

MaskUpload Mask(const std::string& sequence, int64_t index, std::string png,
                std::string annotator = "ann") {
  MaskUpload m;
  m.sequence_id = sequence;
  m.index = index;
  m.png = std::move(png);
  m.ontology = "rellis";
  m.annotator = std::move(annotator);
  return m;
}

TEST_F(SqliteStoreTest, MasksAreStoredReplacedAndUnchanged) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 4, MakePng(4))).ok());
  EXPECT_EQ(*store_->PutMask(Mask("seq", 4, testing::GreyPng(32, 24, 3))),
            MaskOutcome::kStored);
  EXPECT_EQ(*store_->PutMask(Mask("seq", 4, testing::GreyPng(32, 24, 3))),
            MaskOutcome::kUnchanged);
  EXPECT_EQ(*store_->PutMask(Mask("seq", 4, testing::GreyPng(32, 24, 7))),
            MaskOutcome::kReplaced);
  EXPECT_EQ(
      *store_->PutMask(Mask("seq", 4, testing::GreyPng(32, 24, 7), "other")),
      MaskOutcome::kReplaced);
  Reopen();
  absl::StatusOr<std::vector<MaskRecord>> masks = store_->ListMasks("seq");
  ASSERT_TRUE(masks.ok()) << masks.status();
  ASSERT_EQ(masks->size(), 1u);
  EXPECT_EQ((*masks)[0].index, 4);
  EXPECT_EQ((*masks)[0].annotator, "other");
  EXPECT_EQ((*masks)[0].ontology, "rellis");
  EXPECT_EQ((*masks)[0].sha256, Sha256Hex(testing::GreyPng(32, 24, 7)));
  EXPECT_EQ(*store_->ReadMask("seq", 4), testing::GreyPng(32, 24, 7));
  EXPECT_EQ(store_->ReadMask("seq", 0).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(SqliteStoreTest, RejectsBadMasksNamingTheFrame) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  MaskUpload no_ontology = Mask("seq", 0, testing::GreyPng(32, 24, 3));
  no_ontology.ontology.clear();
  struct Case {
    MaskUpload mask;
    absl::StatusCode code;
    const char* why;
  };
  const Case cases[] = {
      {Mask("ghost", 0, testing::GreyPng(32, 24, 3)),
       absl::StatusCode::kNotFound, "unknown sequence"},
      {Mask("seq", 1, testing::GreyPng(32, 24, 3)),
       absl::StatusCode::kOutOfRange, "no such frame"},
      {Mask("seq", 0, testing::GreyPng(33, 24, 3)),
       absl::StatusCode::kInvalidArgument, "other size"},
      {Mask("seq", 0, ""), absl::StatusCode::kInvalidArgument, "empty"},
      {Mask("seq", 0, "garbage"), absl::StatusCode::kInvalidArgument,
       "undecodable"},
      {no_ontology, absl::StatusCode::kInvalidArgument, "no ontology"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<MaskOutcome> put = store_->PutMask(c.mask);
    EXPECT_EQ(put.status().code(), c.code) << c.why << ": " << put.status();
    EXPECT_NE(put.status().message().find(
                  absl::StrCat(c.mask.sequence_id, "/", c.mask.index)),
              absl::string_view::npos)
        << c.why << ": " << put.status();
  }
  EXPECT_TRUE(store_->ListMasks("seq")->empty());
}

TEST(SequenceIdTest, Validates) {
  EXPECT_TRUE(ValidateSequenceId("rellis-00000_front.v2").ok());
  EXPECT_FALSE(ValidateSequenceId("a/b").ok());
  EXPECT_FALSE(ValidateSequenceId(std::string(129, 'a')).ok());
}

TEST(IndexRangesTest, MergesRuns) {
  EXPECT_EQ(IndicesToRanges({}), std::vector<IndexRange>{});
  EXPECT_EQ(IndicesToRanges({0, 1, 2, 4, 6, 7}),
            (std::vector<IndexRange>{{0, 3}, {4, 5}, {6, 8}}));
}

}  // namespace
}  // namespace transeg::store
