#include "client/rpc/live_window.h"

#include <atomic>
#include <chrono>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace transeg::client {
namespace {

using Admission = LiveWindow::Admission;
using ::testing::HasSubstr;

TEST(LiveWindowTest, RealTimeSourceDropsWhatFindsTheWindowFull) {
  LiveWindow window({.max_in_flight = 2, .drop_when_full = true});
  EXPECT_EQ(window.Admit(0), Admission::kSend);
  EXPECT_EQ(window.Admit(1), Admission::kSend);
  EXPECT_EQ(window.Admit(2), Admission::kDropped);
  EXPECT_EQ(window.Admit(3), Admission::kDropped);
  ASSERT_TRUE(window.Complete(0).ok());
  EXPECT_EQ(window.Admit(4), Admission::kSend);
  EXPECT_EQ(window.admitted(), 3);
  EXPECT_EQ(window.dropped(), 2);
  EXPECT_EQ(window.max_in_flight_seen(), 2);
}

TEST(LiveWindowTest, ResultsMustComeForTheOldestFrameInFlight) {
  LiveWindow window({.max_in_flight = 3, .drop_when_full = true});
  ASSERT_EQ(window.Admit(10), Admission::kSend);
  ASSERT_EQ(window.Admit(12), Admission::kSend);
  absl::StatusOr<double> early = window.Complete(12);
  EXPECT_EQ(early.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(early.status().message(),
              HasSubstr("result for frame 12 where frame 10 was due"));
  absl::StatusOr<double> oldest = window.Complete(10);
  ASSERT_TRUE(oldest.ok()) << oldest.status();
  EXPECT_GE(*oldest, 0.0);
  EXPECT_TRUE(window.Complete(12).ok());
  absl::StatusOr<double> extra = window.Complete(13);
  EXPECT_EQ(extra.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(extra.status().message(), HasSubstr("no frame was in flight"));
}

TEST(LiveWindowTest, RecordedSourceWaitsForAPlaceAndLosesNothing) {
  LiveWindow window({.max_in_flight = 2, .drop_when_full = false});
  ASSERT_EQ(window.Admit(0), Admission::kSend);
  ASSERT_EQ(window.Admit(1), Admission::kSend);
  std::atomic<bool> third_admitted{false};
  std::thread sender([&] {
    EXPECT_EQ(window.Admit(2), Admission::kSend);
    third_admitted = true;
  });
  // Frame 2 must wait while frames 0 and 1 are in flight. (A sender that
  // did not wait would have been admitted within this pause.)
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_FALSE(third_admitted);
  EXPECT_EQ(window.admitted(), 2);
  ASSERT_TRUE(window.Complete(0).ok());
  sender.join();
  EXPECT_TRUE(third_admitted);
  EXPECT_EQ(window.admitted(), 3);
  EXPECT_EQ(window.dropped(), 0);
}

TEST(LiveWindowTest, CloseReleasesAWaitingSenderAndRefusesLaterFrames) {
  LiveWindow window({.max_in_flight = 1, .drop_when_full = false});
  ASSERT_EQ(window.Admit(0), Admission::kSend);
  std::thread sender([&] { EXPECT_EQ(window.Admit(1), Admission::kClosed); });
  window.Close();
  sender.join();
  EXPECT_EQ(window.Admit(2), Admission::kClosed);
  LiveWindow dropping({.max_in_flight = 1, .drop_when_full = true});
  dropping.Close();
  EXPECT_EQ(dropping.Admit(0), Admission::kClosed);
  EXPECT_EQ(dropping.dropped(), 0);
}

TEST(LiveWindowTest, ZeroMeansNoBound) {
  LiveWindow window({.max_in_flight = 0, .drop_when_full = true});
  for (int64_t i = 0; i < 100; ++i) {
    ASSERT_EQ(window.Admit(i), Admission::kSend) << i;
  }
  EXPECT_EQ(window.max_in_flight_seen(), 100);
  EXPECT_EQ(window.dropped(), 0);
}

}  // namespace
}  // namespace transeg::client
