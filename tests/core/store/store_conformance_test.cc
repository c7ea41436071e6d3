// The Store contract (core/store/store.h), checked against every back end
// (store_backends.h): each TEST_P runs once per back end, and ctest runs
// each back end as its own entry (store_conformance_test_<backend>). A test
// here states what every Store does; a back end's own tests (schema files,
// connections) live beside it (sqlite_store_test, postgres_store_test).
#include <atomic>
#include <fstream>
#include <latch>
#include <limits>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "core/store/store.h"
#include "core/util/sha256.h"
#include "gtest/gtest.h"
#include "tests/core/store/store_backends.h"
#include "tests/core/store/store_test_data.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::store {
namespace {

using ::transeg::testing::StoreBackend;
using ::transeg::testing::StoreLocation;

class StoreConformanceTest : public ::testing::TestWithParam<StoreBackend> {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<StoreLocation>> location =
        GetParam().make_location();
    if (absl::IsNotFound(location.status())) {
      GTEST_SKIP() << location.status().message();
    }
    ASSERT_TRUE(location.ok()) << location.status();
    location_ = *std::move(location);
    Reopen();
  }
  void Reopen() {
    store_.reset();
    absl::StatusOr<std::unique_ptr<Store>> opened = location_->Open();
    ASSERT_TRUE(opened.ok()) << opened.status();
    store_ = *std::move(opened);
  }
  // A second instance on the same location: another replica, or another
  // process on the same data directory.
  std::unique_ptr<Store> OpenAnother() {
    absl::StatusOr<std::unique_ptr<Store>> opened = location_->Open();
    EXPECT_TRUE(opened.ok()) << opened.status();
    return opened.ok() ? *std::move(opened) : nullptr;
  }

  std::unique_ptr<StoreLocation> location_;
  std::unique_ptr<Store> store_;
};

TEST_P(StoreConformanceTest, StoresAndReadsFrames) {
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

TEST_P(StoreConformanceTest,
       ResendingSameBytesIsNoOpDifferentBytesIsAlreadyExists) {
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

TEST_P(StoreConformanceTest, RejectsBadFramesNamingThem) {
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

TEST_P(StoreConformanceTest, OversizedFrameIsResourceExhausted) {
  store_.reset();
  auto small = location_->Open({.max_frame_bytes = 100});
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_EQ((*small)->PutFrame(Frame("seq", 0, MakePng(0))).status().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST_P(StoreConformanceTest, SurvivesReopen) {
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

TEST_P(StoreConformanceTest, UnknownSequenceAndFrameAreNotFound) {
  EXPECT_EQ(store_->GetSequence("nope").status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->ListFrames("nope", 0, 10).status().code(),
            absl::StatusCode::kNotFound);
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  EXPECT_EQ(store_->ReadFrame("seq", 1).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_P(StoreConformanceTest, CorruptBlobIsDataLossOnRead) {
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  ASSERT_TRUE(location_->CorruptBlob(Sha256Hex(MakePng(0)), "x").ok());
  EXPECT_EQ(store_->ReadFrame("seq", 0).status().code(),
            absl::StatusCode::kDataLoss);
}

TEST_P(StoreConformanceTest, StoresRealDavisJpegs) {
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

TEST_P(StoreConformanceTest, MasksAreStoredReplacedAndUnchanged) {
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

TEST_P(StoreConformanceTest, RejectsBadMasksNamingTheFrame) {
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

TEST_P(StoreConformanceTest, MaskKindsAreKeptApart) {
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

TEST_P(StoreConformanceTest, PicksReplaceTheirRoundOnly) {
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

TEST_P(StoreConformanceTest, RejectedPicksChangeNothing) {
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

TEST_P(StoreConformanceTest,
       FirstFrameWithIntrinsicsSetsThemLaterOnesKeepThem) {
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

TEST_P(StoreConformanceTest, DifferentIntrinsicsAreInvalidArgumentNamingBoth) {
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

TEST_P(StoreConformanceTest, ResentFrameSetsMissingIntrinsics) {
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

TEST_P(StoreConformanceTest, RejectsInvalidIntrinsicsNamingTheValue) {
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

// Ids are ordered byte by byte ("B" < "a"), whatever the database's locale
// (the PostgreSQL test databases collate as ICU en-US by default).
TEST_P(StoreConformanceTest, ListsSequencesInByteOrder) {
  const std::vector<std::string> ids = {"b", "B", "a-2", "a", "A_1", "a.1"};
  for (size_t i = 0; i < ids.size(); ++i) {
    ASSERT_TRUE(
        store_->PutFrame(Frame(ids[i], 0, MakePng(static_cast<int>(i)))).ok());
  }
  absl::StatusOr<std::vector<SequenceInfo>> all = store_->ListSequences();
  ASSERT_TRUE(all.ok()) << all.status();
  std::vector<std::string> listed;
  for (const SequenceInfo& info : *all) listed.push_back(info.id);
  EXPECT_EQ(listed,
            (std::vector<std::string>{"A_1", "B", "a", "a-2", "a.1", "b"}));
}

// Several threads of one server use one store at once.
TEST_P(StoreConformanceTest, ThreadsShareOneStore) {
  constexpr int kThreads = 4;
  constexpr int kFramesEach = 6;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kFramesEach; ++i) {
        const int index = t * kFramesEach + i;
        if (!store_->PutFrame(Frame("seq", index, MakePng(index))).ok()) {
          ++failures;
        }
        if (!store_->GetSequence("seq").ok()) ++failures;
        if (!store_->ReadFrame("seq", index).ok()) ++failures;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  absl::StatusOr<SequenceInfo> info = store_->GetSequence("seq");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, kThreads * kFramesEach);
  EXPECT_EQ(info->stored_ranges,
            (std::vector<IndexRange>{{0, kThreads * kFramesEach}}));
}

// Two instances (replicas) start at the same moment, each writing `put(i)`
// for instance i; returns both results.
template <typename Result>
std::pair<Result, Result> Race(Store& a, Store& b,
                               const std::function<Result(Store&, int)>& put) {
  std::latch start(2);
  std::optional<Result> first;
  std::optional<Result> second;
  std::thread other([&] {
    start.arrive_and_wait();
    second = put(b, 1);
  });
  start.arrive_and_wait();
  first = put(a, 0);
  other.join();
  return {*std::move(first), *std::move(second)};
}

// Write-once across instances: of two uploads of different bytes to one
// index, exactly one is stored and the other is ALREADY_EXISTS; the same
// bytes twice are stored once and found present once.
TEST_P(StoreConformanceTest, TwoInstancesRacingForOneIndexOneWins) {
  std::unique_ptr<Store> other = OpenAnother();
  ASSERT_NE(other, nullptr);
  ASSERT_TRUE(store_->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  constexpr int kRounds = 12;
  for (int index = 1; index <= kRounds; ++index) {
    auto [a, b] = Race<absl::StatusOr<PutOutcome>>(
        *store_, *other, [index](Store& s, int who) {
          return s.PutFrame(Frame("seq", index, MakePng(100 * index + who)));
        });
    ASSERT_TRUE(a.ok() != b.ok())
        << "index " << index << ": " << a.status() << " / " << b.status();
    const absl::StatusOr<PutOutcome>& winner = a.ok() ? a : b;
    const absl::StatusOr<PutOutcome>& loser = a.ok() ? b : a;
    EXPECT_EQ(*winner, PutOutcome::kStored);
    EXPECT_EQ(loser.status().code(), absl::StatusCode::kAlreadyExists)
        << loser.status();
    const int who = a.ok() ? 0 : 1;
    EXPECT_EQ(*store_->ReadFrame("seq", index), MakePng(100 * index + who));
    EXPECT_EQ(*other->ReadFrame("seq", index), MakePng(100 * index + who));
  }
  for (int index = kRounds + 1; index <= 2 * kRounds; ++index) {
    auto [a, b] = Race<absl::StatusOr<PutOutcome>>(
        *store_, *other, [index](Store& s, int) {
          return s.PutFrame(Frame("seq", index, MakePng(index)));
        });
    ASSERT_TRUE(a.ok() && b.ok()) << a.status() << " / " << b.status();
    EXPECT_EQ((*a == PutOutcome::kStored) + (*b == PutOutcome::kStored), 1)
        << "index " << index << " was stored twice or never";
  }
  EXPECT_EQ(store_->GetSequence("seq")->frame_count, 2 * kRounds + 1);
}

// The size rule across instances: the first frames of a new sequence, of
// two sizes, sent at once by two instances: one size wins, the other frame
// is INVALID_ARGUMENT, and the sequence holds frames of one size only.
TEST_P(StoreConformanceTest, TwoInstancesCreatingOneSequenceAgreeOnItsSize) {
  std::unique_ptr<Store> other = OpenAnother();
  ASSERT_NE(other, nullptr);
  for (int round = 0; round < 8; ++round) {
    const std::string id = absl::StrCat("new", round);
    auto [a, b] = Race<absl::StatusOr<PutOutcome>>(
        *store_, *other, [&id](Store& s, int who) {
          return s.PutFrame(Frame(
              id, who, who == 0 ? MakePng(who, 32, 24) : MakePng(who, 16, 16)));
        });
    ASSERT_TRUE(a.ok() != b.ok()) << a.status() << " / " << b.status();
    const absl::StatusOr<PutOutcome>& loser = a.ok() ? b : a;
    EXPECT_EQ(loser.status().code(), absl::StatusCode::kInvalidArgument)
        << loser.status();
    absl::StatusOr<SequenceInfo> info = store_->GetSequence(id);
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(info->frame_count, 1);
    EXPECT_EQ(info->width, a.ok() ? 32 : 16);
  }
}

// The intrinsics rule across instances: two frames with different
// intrinsics sent at once to a sequence that has none: one sets them, the
// other is INVALID_ARGUMENT. (Without a lock held from the read of the
// sequence to the commit, both would pass and the sequence would hold a
// frame whose intrinsics are not its own.)
TEST_P(StoreConformanceTest, TwoInstancesSettingIntrinsicsAgree) {
  std::unique_ptr<Store> other = OpenAnother();
  ASSERT_NE(other, nullptr);
  CameraIntrinsics k1 = kKitti;
  CameraIntrinsics k2 = kKitti;
  k2.fx += 1;
  for (int round = 0; round < 8; ++round) {
    const std::string id = absl::StrCat("k", round);
    ASSERT_TRUE(store_->PutFrame(Frame(id, 0, MakePng(0))).ok());
    auto [a, b] = Race<absl::StatusOr<PutOutcome>>(
        *store_, *other, [&](Store& s, int who) {
          return s.PutFrame(WithIntrinsics(Frame(id, 1 + who, MakePng(1 + who)),
                                           who == 0 ? k1 : k2));
        });
    ASSERT_TRUE(a.ok() != b.ok()) << a.status() << " / " << b.status();
    const absl::StatusOr<PutOutcome>& loser = a.ok() ? b : a;
    EXPECT_EQ(loser.status().code(), absl::StatusCode::kInvalidArgument)
        << loser.status();
    absl::StatusOr<SequenceInfo> info = store_->GetSequence(id);
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(info->frame_count, 2);
    ASSERT_TRUE(info->intrinsics.has_value());
    EXPECT_EQ(*info->intrinsics, a.ok() ? k1 : k2);
  }
}

// Two instances fill one new sequence, each its own indices, at once:
// every frame is stored.
TEST_P(StoreConformanceTest, TwoInstancesFillOneNewSequence) {
  std::unique_ptr<Store> other = OpenAnother();
  ASSERT_NE(other, nullptr);
  constexpr int kFrames = 24;
  std::atomic<int> failures{0};
  std::latch start(2);
  auto fill = [&](Store& s, int parity) {
    start.arrive_and_wait();
    for (int index = parity; index < kFrames; index += 2) {
      absl::StatusOr<PutOutcome> put =
          s.PutFrame(Frame("shared", index, MakePng(index)));
      if (!put.ok() || *put != PutOutcome::kStored) ++failures;
    }
  };
  std::thread odd([&] { fill(*other, 1); });
  fill(*store_, 0);
  odd.join();
  EXPECT_EQ(failures.load(), 0);
  absl::StatusOr<SequenceInfo> info = other->GetSequence("shared");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frame_count, kFrames);
  EXPECT_EQ(info->stored_ranges, (std::vector<IndexRange>{{0, kFrames}}));
  EXPECT_EQ(info->width, 32);
  for (int index = 0; index < kFrames; ++index) {
    EXPECT_EQ(*store_->ReadFrame("shared", index), MakePng(index));
  }
}

// Several instances open one fresh location at once (replicas starting
// together): all succeed, and the schema is made once.
TEST_P(StoreConformanceTest, InstancesOpeningAFreshLocationAtOnce) {
  store_.reset();
  absl::StatusOr<std::unique_ptr<StoreLocation>> fresh =
      GetParam().make_location();
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  constexpr int kInstances = 4;
  std::vector<absl::StatusOr<std::unique_ptr<Store>>> opened;
  for (int i = 0; i < kInstances; ++i) {
    opened.emplace_back(absl::UnknownError("not run"));
  }
  std::latch start(kInstances);
  std::vector<std::thread> threads;
  for (int i = 0; i < kInstances; ++i) {
    threads.emplace_back([&, i] {
      start.arrive_and_wait();
      opened[i] = (*fresh)->Open();
    });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kInstances; ++i) {
    ASSERT_TRUE(opened[i].ok())
        << "instance " << i << ": " << opened[i].status();
  }
  ASSERT_TRUE((*opened[0])->PutFrame(Frame("seq", 0, MakePng(0))).ok());
  EXPECT_EQ(*(*opened[kInstances - 1])->ReadFrame("seq", 0), MakePng(0));
}

// Every back end of AllStoreBackends() has a ctest entry: a back end left
// out of TRANSEG_STORE_BACKENDS (CMakeLists.txt) would run in no entry.
TEST(StoreBackendsTest, EachBackendHasACtestEntry) {
  std::vector<std::string> names;
  for (const StoreBackend& backend : testing::AllStoreBackends()) {
    names.push_back(backend.name);
  }
  const std::vector<std::string> in_cmake =
      absl::StrSplit(TRANSEG_STORE_BACKENDS, ',');
  EXPECT_EQ(names, in_cmake);
}

INSTANTIATE_TEST_SUITE_P(Backends, StoreConformanceTest,
                         ::testing::ValuesIn(testing::AllStoreBackends()),
                         testing::BackendName);

}  // namespace
}  // namespace transeg::store
