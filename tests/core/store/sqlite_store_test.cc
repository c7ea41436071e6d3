#include "core/store/sqlite_store.h"

#include <sqlite3.h>

#include <fstream>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/store/file_blob_store.h"
#include "core/util/sha256.h"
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
                std::string author = "ann",
                MaskKind kind = MaskKind::kAnnotation) {
  MaskUpload m;
  m.sequence_id = sequence;
  m.index = index;
  m.png = std::move(png);
  m.ontology = "rellis";
  m.author = std::move(author);
  m.kind = kind;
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
  absl::StatusOr<std::vector<MaskRecord>> masks =
      store_->ListMasks("seq", MaskKind::kAnnotation);
  ASSERT_TRUE(masks.ok()) << masks.status();
  ASSERT_EQ(masks->size(), 1u);
  EXPECT_EQ((*masks)[0].index, 4);
  EXPECT_EQ((*masks)[0].author, "other");
  EXPECT_EQ((*masks)[0].ontology, "rellis");
  EXPECT_EQ((*masks)[0].sha256, Sha256Hex(testing::GreyPng(32, 24, 7)));
  EXPECT_EQ(*store_->ReadMask("seq", 4, MaskKind::kAnnotation),
            testing::GreyPng(32, 24, 7));
  EXPECT_EQ(store_->ReadMask("seq", 0, MaskKind::kAnnotation).status().code(),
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
  MaskUpload bad_confidence = Mask("seq", 0, testing::GreyPng(32, 24, 3));
  bad_confidence.confidence = 1.5;
  EXPECT_EQ(store_->PutMask(bad_confidence).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(store_->ListMasks("seq", MaskKind::kAnnotation)->empty());
}

TEST_F(SqliteStoreTest, MaskKindsAreKeptApart) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 2, MakePng(2))).ok());
  MaskUpload prediction = Mask("seq", 2, testing::GreyPng(32, 24, 5), "model",
                               MaskKind::kPrediction);
  prediction.confidence = 0.75;
  ASSERT_EQ(*store_->PutMask(Mask("seq", 2, testing::GreyPng(32, 24, 3))),
            MaskOutcome::kStored);
  ASSERT_EQ(*store_->PutMask(Mask("seq", 2, testing::GreyPng(32, 24, 4), "ci",
                                  MaskKind::kGroundTruth)),
            MaskOutcome::kStored);
  ASSERT_EQ(*store_->PutMask(prediction), MaskOutcome::kStored);
  prediction.confidence = 0.5;
  EXPECT_EQ(*store_->PutMask(prediction), MaskOutcome::kReplaced);
  Reopen();
  EXPECT_EQ(*store_->ReadMask("seq", 2, MaskKind::kAnnotation),
            testing::GreyPng(32, 24, 3));
  EXPECT_EQ(*store_->ReadMask("seq", 2, MaskKind::kGroundTruth),
            testing::GreyPng(32, 24, 4));
  EXPECT_EQ(*store_->ReadMask("seq", 2, MaskKind::kPrediction),
            testing::GreyPng(32, 24, 5));
  absl::StatusOr<std::vector<MaskRecord>> predictions =
      store_->ListMasks("seq", MaskKind::kPrediction);
  ASSERT_TRUE(predictions.ok()) << predictions.status();
  ASSERT_EQ(predictions->size(), 1u);
  EXPECT_EQ((*predictions)[0].kind, MaskKind::kPrediction);
  EXPECT_EQ((*predictions)[0].author, "model");
  EXPECT_EQ((*predictions)[0].confidence, 0.5);
}

PickRecord Pick(const std::string& sequence, int64_t index, int round,
                int rank) {
  PickRecord p;
  p.sequence_id = sequence;
  p.index = index;
  p.round = round;
  p.rank = rank;
  p.diversity = 1.5 + rank;
  p.uncertainty = 0.25;
  p.score = p.diversity + 0.25;
  p.strategy = "diversity";
  p.batch = {index, index + 3};
  return p;
}

TEST_F(SqliteStoreTest, PicksReplaceTheirRoundOnly) {
  for (int64_t i = 0; i < 6; ++i) {
    ASSERT_TRUE(store_->PutFrame(Frame("a", i, MakePng(i))).ok());
    ASSERT_TRUE(store_->PutFrame(Frame("b", i, MakePng(10 + i))).ok());
  }
  ASSERT_TRUE(
      store_->PutPicks(0, {"a", "b"}, {Pick("a", 0, 0, 0), Pick("b", 3, 0, 1)})
          .ok());
  ASSERT_TRUE(store_->PutPicks(1, {"a"}, {Pick("a", 4, 1, 0)}).ok());
  // Round 0 again over "a" only: b's round-0 pick stays.
  ASSERT_TRUE(store_->PutPicks(0, {"a"}, {Pick("a", 2, 0, 0)}).ok());
  Reopen();
  absl::StatusOr<std::vector<PickRecord>> a = store_->ListPicks("a");
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_EQ(a->size(), 2u);
  EXPECT_EQ((*a)[0].index, 2);
  EXPECT_EQ((*a)[0].round, 0);
  EXPECT_EQ((*a)[1].index, 4);
  EXPECT_EQ((*a)[1].round, 1);
  EXPECT_EQ((*a)[1].batch, (IndexRange{4, 7}));
  EXPECT_EQ((*a)[1].diversity, 1.5);
  EXPECT_EQ((*a)[1].strategy, "diversity");
  absl::StatusOr<std::vector<PickRecord>> b = store_->ListPicks("b");
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_EQ(b->size(), 1u);
  EXPECT_EQ((*b)[0].index, 3);
  EXPECT_EQ((*b)[0].rank, 1);
}

TEST_F(SqliteStoreTest, RejectedPicksChangeNothing) {
  ASSERT_TRUE(store_->PutFrame(Frame("a", 0, MakePng(0))).ok());
  ASSERT_TRUE(store_->PutPicks(0, {"a"}, {Pick("a", 0, 0, 0)}).ok());
  EXPECT_EQ(store_->PutPicks(0, {"a"}, {Pick("a", 9, 0, 0)}).code(),
            absl::StatusCode::kOutOfRange);
  EXPECT_EQ(store_->PutPicks(0, {"ghost"}, {}).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->PutPicks(0, {"a"}, {Pick("a", 0, 1, 0)}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->PutPicks(-1, {"a"}, {}).code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<std::vector<PickRecord>> a = store_->ListPicks("a");
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_EQ(a->size(), 1u);
  EXPECT_EQ((*a)[0].index, 0);
}

// A schema-2 database (one annotation per frame in `masks`) opens as
// schema 3 with its masks kept as annotations.
TEST(SqliteStoreMigrationTest, UpgradesSchema2Masks) {
  testing::ScopedTempDir dir;
  const std::string png = testing::GreyPng(32, 24, 3);
  {
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenSqliteStore({.data_dir = dir.path()});
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->PutFrame(Frame("seq", 1, MakePng(1))).ok());
    ASSERT_TRUE((*store)->PutMask(Mask("seq", 1, png, "old")).ok());
  }
  // Turn the database back into what schema 2 wrote.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  const char* downgrade = R"sql(
    CREATE TABLE masks (sequence_id TEXT NOT NULL, idx INTEGER NOT NULL,
      sha256 TEXT NOT NULL, ontology TEXT NOT NULL, annotator TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, idx)) WITHOUT ROWID;
    INSERT INTO masks SELECT sequence_id, idx, sha256, ontology, author,
      size_bytes, stored_ns FROM label_maps;
    DROP TABLE label_maps;
    DROP TABLE picks;
    ALTER TABLE sequences DROP COLUMN fx;
    ALTER TABLE sequences DROP COLUMN fy;
    ALTER TABLE sequences DROP COLUMN cx;
    ALTER TABLE sequences DROP COLUMN cy;
    PRAGMA user_version = 2;
  )sql";
  ASSERT_EQ(sqlite3_exec(db, downgrade, nullptr, nullptr, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);

  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenSqliteStore({.data_dir = dir.path()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<std::vector<MaskRecord>> masks =
      (*store)->ListMasks("seq", MaskKind::kAnnotation);
  ASSERT_TRUE(masks.ok()) << masks.status();
  ASSERT_EQ(masks->size(), 1u);
  EXPECT_EQ((*masks)[0].author, "old");
  EXPECT_EQ(*(*store)->ReadMask("seq", 1, MaskKind::kAnnotation), png);
  EXPECT_TRUE((*store)->ListPicks("seq")->empty());
}

// KITTI's raw-data camera 2, in pixels.
constexpr CameraIntrinsics kKitti{721.5377, 721.5377, 609.5593, 172.854};

FrameUpload WithIntrinsics(FrameUpload frame, const CameraIntrinsics& k) {
  frame.intrinsics = k;
  return frame;
}

TEST_F(SqliteStoreTest, FirstFrameWithIntrinsicsSetsThemLaterOnesKeepThem) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  EXPECT_FALSE(store_->GetSequence("seq")->intrinsics.has_value());
  EXPECT_EQ(
      *store_->PutFrame(WithIntrinsics(Frame("seq", 1, MakePng(1)), kKitti)),
      PutOutcome::kStored);
  // Frames without intrinsics stay welcome; the same ones again too.
  EXPECT_EQ(*store_->PutFrame(Frame("seq", 2, MakePng(2))),
            PutOutcome::kStored);
  EXPECT_EQ(
      *store_->PutFrame(WithIntrinsics(Frame("seq", 3, MakePng(3)), kKitti)),
      PutOutcome::kStored);
  Reopen();
  absl::StatusOr<SequenceInfo> info = store_->GetSequence("seq");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, 4);
  ASSERT_TRUE(info->intrinsics.has_value());
  // Exact: REAL columns hold the doubles bit for bit.
  EXPECT_EQ(*info->intrinsics, kKitti);
  ASSERT_TRUE(store_->PutFrame(Frame("other", 0, MakePng(9))).ok());
  absl::StatusOr<std::vector<SequenceInfo>> all = store_->ListSequences();
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_FALSE((*all)[0].intrinsics.has_value());  // "other"
  ASSERT_TRUE((*all)[1].intrinsics.has_value());   // "seq"
  EXPECT_EQ(*(*all)[1].intrinsics, kKitti);
}

TEST_F(SqliteStoreTest, DifferentIntrinsicsAreInvalidArgumentNamingBoth) {
  ASSERT_TRUE(
      store_->PutFrame(WithIntrinsics(Frame("seq", 0, MakePng(0)), kKitti))
          .ok());
  CameraIntrinsics other = kKitti;
  other.cx += 1e-9;  // a different calibration, however close
  absl::StatusOr<PutOutcome> put =
      store_->PutFrame(WithIntrinsics(Frame("seq", 1, MakePng(1)), other));
  EXPECT_EQ(put.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(put.status().message().find("frame seq/1"), absl::string_view::npos)
      << put.status();
  EXPECT_NE(put.status().message().find(FormatIntrinsics(other)),
            absl::string_view::npos)
      << put.status();
  EXPECT_NE(put.status().message().find(FormatIntrinsics(kKitti)),
            absl::string_view::npos)
      << put.status();
  EXPECT_NE(FormatIntrinsics(other), FormatIntrinsics(kKitti));
  // Nothing of the rejected frame was kept, the sequence's intrinsics stay.
  EXPECT_EQ(store_->GetSequence("seq")->frame_count, 1);
  EXPECT_EQ(*store_->GetSequence("seq")->intrinsics, kKitti);
  // A re-sent stored frame is held to the same rule.
  EXPECT_EQ(store_->PutFrame(WithIntrinsics(Frame("seq", 0, MakePng(0)), other))
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(SqliteStoreTest, ResentFrameSetsMissingIntrinsics) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  const int64_t updated = store_->GetSequence("seq")->updated_time_ns;
  EXPECT_EQ(
      *store_->PutFrame(WithIntrinsics(Frame("seq", 0, MakePng(0)), kKitti)),
      PutOutcome::kAlreadyPresent);
  absl::StatusOr<SequenceInfo> info = store_->GetSequence("seq");
  ASSERT_TRUE(info->intrinsics.has_value());
  EXPECT_EQ(*info->intrinsics, kKitti);
  // No frame was stored, so the sequence's update time stays.
  EXPECT_EQ(info->updated_time_ns, updated);
  EXPECT_EQ(info->frame_count, 1);
}

TEST_F(SqliteStoreTest, RejectsInvalidIntrinsicsNamingTheValue) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::pair<CameraIntrinsics, std::string> bad[] = {
      {{0, 700, 320, 240}, "focal lengths must be > 0"},
      {{700, -1, 320, 240}, "focal lengths must be > 0"},
      {{700, 700, nan, 240}, "cx = nan is not finite"},
      {{700, 700, 320, inf}, "cy = inf is not finite"},
      {{inf, 700, 320, 240}, "fx = inf is not finite"},
  };
  for (const auto& [k, why] : bad) {
    absl::StatusOr<PutOutcome> put =
        store_->PutFrame(WithIntrinsics(Frame("seq", 0, MakePng(0)), k));
    EXPECT_EQ(put.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(put.status().message().find("frame seq/0: intrinsics"),
              absl::string_view::npos)
        << put.status();
    EXPECT_NE(put.status().message().find(why), absl::string_view::npos)
        << put.status();
  }
  EXPECT_EQ(store_->GetSequence("seq").status().code(),
            absl::StatusCode::kNotFound);
}

// A database as schema 3 wrote it (its CREATE statements verbatim) opens as
// schema 4: its sequences have no intrinsics, its frames are intact, and a
// later upload sets the intrinsics.
TEST(SqliteStoreMigrationTest, UpgradesSchema3WithoutIntrinsics) {
  testing::ScopedTempDir dir;
  const std::string png = MakePng(7);
  {
    absl::StatusOr<std::unique_ptr<FileBlobStore>> blobs =
        FileBlobStore::Open(dir.path() / "blobs");
    ASSERT_TRUE(blobs.ok()) << blobs.status();
    ASSERT_TRUE((*blobs)->Put(png).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  const std::string schema3 = absl::StrFormat(R"sql(
    CREATE TABLE sequences (
      id TEXT PRIMARY KEY, width INTEGER NOT NULL, height INTEGER NOT NULL,
      created_ns INTEGER NOT NULL, updated_ns INTEGER NOT NULL) WITHOUT ROWID;
    CREATE TABLE frames (
      sequence_id TEXT NOT NULL REFERENCES sequences(id),
      idx INTEGER NOT NULL, sha256 TEXT NOT NULL, format TEXT NOT NULL,
      size_bytes INTEGER NOT NULL, capture_time_ns INTEGER NOT NULL,
      camera_id TEXT NOT NULL, robot_id TEXT NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, idx)) WITHOUT ROWID;
    CREATE TABLE label_maps (
      sequence_id TEXT NOT NULL, idx INTEGER NOT NULL, kind TEXT NOT NULL,
      sha256 TEXT NOT NULL, ontology TEXT NOT NULL, author TEXT NOT NULL,
      confidence REAL NOT NULL, size_bytes INTEGER NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, kind, idx),
      FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx))
      WITHOUT ROWID;
    CREATE TABLE picks (
      sequence_id TEXT NOT NULL, round INTEGER NOT NULL,
      rank INTEGER NOT NULL, idx INTEGER NOT NULL, diversity REAL NOT NULL,
      uncertainty REAL NOT NULL, score REAL NOT NULL, strategy TEXT NOT NULL,
      batch_begin INTEGER NOT NULL, batch_end INTEGER NOT NULL,
      stored_ns INTEGER NOT NULL,
      PRIMARY KEY (sequence_id, round, rank),
      FOREIGN KEY (sequence_id, idx) REFERENCES frames(sequence_id, idx))
      WITHOUT ROWID;
    INSERT INTO sequences VALUES ('old', 32, 24, 100, 200);
    INSERT INTO frames VALUES ('old', 7, '%s', 'png', %d, 1007, 'front', '',
                               200);
    PRAGMA user_version = 3;
  )sql",
                                              Sha256Hex(png), png.size());
  ASSERT_EQ(sqlite3_exec(db, schema3.c_str(), nullptr, nullptr, nullptr),
            SQLITE_OK)
      << sqlite3_errmsg(db);
  sqlite3_close(db);

  {
    absl::StatusOr<std::unique_ptr<Store>> store =
        OpenSqliteStore({.data_dir = dir.path()});
    ASSERT_TRUE(store.ok()) << store.status();
    absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("old");
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_FALSE(info->intrinsics.has_value());
    EXPECT_EQ(info->frame_count, 1);
    EXPECT_EQ(info->stored_ranges, (std::vector<IndexRange>{{7, 8}}));
    EXPECT_EQ(info->created_time_ns, 100);
    EXPECT_EQ(*(*store)->ReadFrame("old", 7), png);
    absl::StatusOr<std::vector<FrameRecord>> records =
        (*store)->ListFrames("old", 0, 100);
    ASSERT_TRUE(records.ok()) << records.status();
    ASSERT_EQ(records->size(), 1u);
    EXPECT_EQ((*records)[0].camera_id, "front");
    EXPECT_EQ((*records)[0].capture_time_ns, 1007);
    EXPECT_EQ(*(*store)->PutFrame(
                  WithIntrinsics(Frame("old", 8, MakePng(8)), kKitti)),
              PutOutcome::kStored);
  }
  absl::StatusOr<std::unique_ptr<Store>> store =
      OpenSqliteStore({.data_dir = dir.path()});
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<SequenceInfo> info = (*store)->GetSequence("old");
  ASSERT_TRUE(info.ok()) << info.status();
  ASSERT_TRUE(info->intrinsics.has_value());
  EXPECT_EQ(*info->intrinsics, kKitti);
  EXPECT_EQ(info->frame_count, 2);

  ASSERT_EQ(sqlite3_open((dir.path() / "transeg.db").c_str(), &db), SQLITE_OK);
  sqlite3_stmt* version = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &version, nullptr),
      SQLITE_OK);
  ASSERT_EQ(sqlite3_step(version), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(version, 0), 4);
  sqlite3_finalize(version);
  sqlite3_close(db);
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
