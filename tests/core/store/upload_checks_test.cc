#include "core/store/upload_checks.h"

#include <optional>
#include <string>

#include "gtest/gtest.h"
#include "tests/core/store/store_test_data.h"

namespace transeg::store {
namespace {

FrameRecord Described(const std::string& digest, int width, int height) {
  FrameRecord r;
  r.sha256 = digest;
  r.width = width;
  r.height = height;
  return r;
}

// PlanFrameWrite is the whole decision of a PutFrame transaction, the same
// for every back end: one row per case of what the transaction read.
TEST(PlanFrameWriteTest, DecidesFromWhatTheTransactionRead) {
  constexpr CameraIntrinsics kOther{700, 700, 320, 240};
  const StoredSequence plain{32, 24, std::nullopt};
  const StoredSequence calibrated{32, 24, kKitti};
  struct Case {
    const char* why;
    std::optional<CameraIntrinsics> frame_intrinsics;
    std::string stored_digest;
    std::optional<StoredSequence> sequence;
    int width;
    absl::StatusCode code;
    bool insert_frame;
    bool set_intrinsics;
  };
  const Case cases[] = {
      {"new sequence",
       {},
       "",
       std::nullopt,
       32,
       absl::StatusCode::kOk,
       true,
       false},
      {"new sequence with intrinsics", kKitti, "", std::nullopt, 32,
       absl::StatusCode::kOk, true, true},
      {"free index", {}, "", plain, 32, absl::StatusCode::kOk, true, false},
      {"same bytes", {}, "d", plain, 0, absl::StatusCode::kOk, false, false},
      {"same bytes bring intrinsics", kKitti, "d", plain, 0,
       absl::StatusCode::kOk, false, true},
      {"same bytes, same intrinsics", kKitti, "d", calibrated, 0,
       absl::StatusCode::kOk, false, false},
      {"same bytes, other intrinsics", kOther, "d", calibrated, 0,
       absl::StatusCode::kInvalidArgument, false, false},
      {"other bytes",
       {},
       "e",
       plain,
       32,
       absl::StatusCode::kAlreadyExists,
       false,
       false},
      {"other size",
       {},
       "",
       plain,
       16,
       absl::StatusCode::kInvalidArgument,
       false,
       false},
      {"other intrinsics", kOther, "", calibrated, 32,
       absl::StatusCode::kInvalidArgument, false, false},
      {"no intrinsics into a calibrated sequence",
       {},
       "",
       calibrated,
       32,
       absl::StatusCode::kOk,
       true,
       false},
  };
  for (const Case& c : cases) {
    FrameUpload frame = Frame("seq", 3, "bytes");
    frame.intrinsics = c.frame_intrinsics;
    absl::StatusOr<FrameWrite> write = PlanFrameWrite(
        frame, Described("d", c.width, 24), c.stored_digest, c.sequence);
    EXPECT_EQ(write.status().code(), c.code) << c.why << ": " << write.status();
    if (!write.ok()) {
      EXPECT_NE(write.status().message().find("frame seq/3"),
                absl::string_view::npos)
          << c.why << ": " << write.status();
      continue;
    }
    EXPECT_EQ(write->insert_frame, c.insert_frame) << c.why;
    EXPECT_EQ(write->set_intrinsics, c.set_intrinsics) << c.why;
  }
}

TEST(CheckFrameUploadTest, ChecksInTheDocumentedOrder) {
  // An empty frame with a bad id is rejected for its id, named by it.
  absl::Status s = CheckFrameUpload(Frame("bad id", 0, ""), 10);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("frame bad id/0: sequence id"),
            absl::string_view::npos)
      << s;
  s = CheckFrameUpload(Frame("seq", 0, std::string(11, 'x')), 10);
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted) << s;
  EXPECT_TRUE(CheckFrameUpload(Frame("seq", 0, std::string(10, 'x')), 10).ok());
}

TEST(DescribeFrameTest, LearnsFormatAndSizeFromTheBytes) {
  absl::StatusOr<FrameRecord> png =
      DescribeFrame(Frame("seq", 0, MakePng(1, 20, 10)), "d", 1 << 20);
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->format, "png");
  EXPECT_EQ(png->width, 20);
  EXPECT_EQ(png->height, 10);
  EXPECT_EQ(png->sha256, "d");
  EXPECT_EQ(png->size_bytes, static_cast<int64_t>(MakePng(1, 20, 10).size()));
  absl::StatusOr<FrameRecord> big =
      DescribeFrame(Frame("seq", 0, MakePng(1, 20, 10)), "d", 199);
  EXPECT_EQ(big.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(CheckMaskUploadTest, NamesTheFrame) {
  MaskUpload m = Mask("seq", 2, "png");
  m.confidence = -0.5;
  absl::Status s = CheckMaskUpload(m, 100);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(),
            "mask of frame seq/2: confidence -0.5 is outside [0, 1]");
  EXPECT_EQ(CheckMaskUpload(Mask("seq", 2, std::string(101, 'x')), 100).code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(CheckPickInRoundTest, RoundAndSequenceMustBeTheCallsOwn) {
  EXPECT_TRUE(CheckPickInRound(Pick("a", 0, 1, 0), 1, {"a", "b"}).ok());
  EXPECT_EQ(CheckPickInRound(Pick("a", 0, 2, 0), 1, {"a"}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CheckPickInRound(Pick("c", 0, 1, 0), 1, {"a", "b"}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CheckPicksRound(-1).code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace transeg::store
