// File: tests/server/small_store.h
//
// SmallStoreTest: the store the server/jobs tests run on, a real SQLite
// store in a temporary directory holding sequence "s" with frames 0..4 of
// 8 x 6 noise (PNG). Header-only: a test target needs transeg_core_store.
#ifndef TRANSEG_TESTS_SERVER_SMALL_STORE_H_
#define TRANSEG_TESTS_SERVER_SMALL_STORE_H_

#include <memory>
#include <utility>

#include "core/store/sqlite_store.h"
#include "core/store/store.h"
#include "gtest/gtest.h"
#include "tests/testing/sample_data.h"
#include "tests/testing/test_images.h"

namespace transeg::server {

class SmallStoreTest : public ::testing::Test {
 protected:
  static constexpr int kFrames = 5;
  static constexpr int kWidth = 8;
  static constexpr int kHeight = 6;

  void SetUp() override {
    absl::StatusOr<std::unique_ptr<store::Store>> opened =
        store::OpenSqliteStore({.data_dir = dir_.path()});
    ASSERT_TRUE(opened.ok()) << opened.status();
    store_ = *std::move(opened);
    for (int i = 0; i < kFrames; ++i) {
      store::FrameUpload frame;
      frame.sequence_id = "s";
      frame.index = i;
      frame.encoded = testing::NoisePng(kWidth, kHeight, i);
      ASSERT_TRUE(store_->PutFrame(frame).ok());
    }
  }

  testing::ScopedTempDir dir_;
  std::unique_ptr<store::Store> store_;
};

}  // namespace transeg::server

#endif  // TRANSEG_TESTS_SERVER_SMALL_STORE_H_
