// Crash safety of every Store back end (store_backends.h): a child process
// writes frames and reports each acknowledged index over a pipe; the parent
// kills it with SIGKILL at random moments (between and during writes),
// reopens the store and checks that (a) every acknowledged frame is present
// with its exact bytes and (b) every visible frame is complete (its blob
// hashes to its digest): no row without its blob.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/store/store.h"
#include "gtest/gtest.h"
#include "opencv2/core.hpp"
#include "opencv2/imgcodecs.hpp"
#include "tests/core/store/store_backends.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::store {
namespace {

// Frames large enough (~200 KB of noise PNG) that a kill often lands inside
// a blob write, not only between frames.
std::string FrameBytes(int64_t index) {
  return testing::NoisePng(400, 160, static_cast<uint64_t>(index) + 1);
}

[[noreturn]] void RunWriter(testing::StoreLocation& location,
                            int64_t first_index, int ack_fd) {
  auto store = location.Open();
  if (!store.ok()) _exit(2);
  for (int64_t index = first_index;; ++index) {
    FrameUpload frame;
    frame.sequence_id = "crash";
    frame.index = index;
    frame.encoded = FrameBytes(index);
    if (!(*store)->PutFrame(frame).ok()) _exit(3);
    // Only now is the frame acknowledged.
    if (write(ack_fd, &index, sizeof(index)) != sizeof(index)) _exit(4);
  }
}

class StoreCrashTest : public ::testing::TestWithParam<testing::StoreBackend> {
};

TEST_P(StoreCrashTest, KilledWriterLosesNothingAcknowledged) {
  absl::StatusOr<std::unique_ptr<testing::StoreLocation>> location =
      GetParam().make_location();
  if (absl::IsNotFound(location.status())) {
    GTEST_SKIP() << location.status().message();
  }
  ASSERT_TRUE(location.ok()) << location.status();
  std::mt19937 rng(12345);
  std::set<int64_t> acknowledged;
  int64_t next_index = 0;
  constexpr int kKills = 12;
  for (int round = 0; round < kKills; ++round) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      close(fds[0]);
      RunWriter(**location, next_index, fds[1]);
    }
    close(fds[1]);
    // Wait for the writer's first acknowledged frame, so that every round
    // makes progress however slow the build (an ASan build needs over
    // 200 ms to open the store), then kill it at a random moment after it:
    // the delays span several frame writes, so kills land both between and
    // inside writes.
    int64_t index;
    const bool first_acknowledged =
        read(fds[0], &index, sizeof(index)) == sizeof(index);
    if (first_acknowledged) {
      acknowledged.insert(index);
      next_index = std::max(next_index, index + 1);
      std::this_thread::sleep_for(std::chrono::milliseconds(
          std::uniform_int_distribution<int>(0, 100)(rng)));
    }
    kill(child, SIGKILL);
    int status = 0;
    ASSERT_EQ(waitpid(child, &status, 0), child);
    ASSERT_TRUE(first_acknowledged)
        << "the writer acknowledged no frame; it exited with status " << status;
    ASSERT_TRUE(WIFSIGNALED(status))
        << "writer exited by itself with " << WEXITSTATUS(status);
    while (read(fds[0], &index, sizeof(index)) == sizeof(index)) {
      acknowledged.insert(index);
      next_index = std::max(next_index, index + 1);
    }
    close(fds[0]);
    // The frame being written when killed may or may not be stored: the next
    // writer starts after it, so both outcomes are exercised.
    next_index += 1;

    auto store = (*location)->Open();
    ASSERT_TRUE(store.ok()) << store.status();
    for (int64_t acked : acknowledged) {
      absl::StatusOr<std::string> bytes = (*store)->ReadFrame("crash", acked);
      ASSERT_TRUE(bytes.ok())
          << "acknowledged frame " << acked << " lost: " << bytes.status();
      ASSERT_EQ(*bytes, FrameBytes(acked)) << "frame " << acked;
    }
    absl::StatusOr<std::vector<FrameRecord>> visible =
        (*store)->ListFrames("crash", 0, next_index + 1);
    ASSERT_TRUE(visible.ok()) << visible.status();
    for (const FrameRecord& record : *visible) {
      absl::StatusOr<std::string> bytes =
          (*store)->ReadFrame("crash", record.index);
      ASSERT_TRUE(bytes.ok()) << "visible frame " << record.index
                              << " is half-written: " << bytes.status();
      EXPECT_EQ(*bytes, FrameBytes(record.index));
    }
  }
  // More than the one frame per round waited for: some kills came after
  // several writes.
  EXPECT_GT(acknowledged.size(), static_cast<size_t>(kKills))
      << "the writer never got past its first frame";
}

INSTANTIATE_TEST_SUITE_P(Backends, StoreCrashTest,
                         ::testing::ValuesIn(testing::AllStoreBackends()),
                         testing::BackendName);

}  // namespace
}  // namespace transeg::store
