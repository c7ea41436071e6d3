// File: tests/testing/sample_data.h
//
// Locates the real sample data (DAVIS, RELLIS-3D, RUGD frames) that tests run
// on. The directory comes from $TRANSEG_SAMPLE_DATA, default "../shared/data"
// relative to the repository root (ctest runs every test there). Where it is
// absent, tests skip with that reason; .ci/run refuses to run without it.
#ifndef TRANSEG_TESTS_TESTING_SAMPLE_DATA_H_
#define TRANSEG_TESTS_TESTING_SAMPLE_DATA_H_

#include <filesystem>
#include <memory>
#include <optional>

#include "core/util/temp_dir.h"
#include "gtest/gtest.h"

namespace transeg::testing {

// Returns the sample-data root if it exists, std::nullopt otherwise.
std::optional<std::filesystem::path> SampleDataDir();

// A temporary directory removed (recursively) when the object dies; aborts
// the test binary when none can be made.
class ScopedTempDir {
 public:
  ScopedTempDir();
  const std::filesystem::path& path() const { return dir_->path(); }

 private:
  std::unique_ptr<TempDir> dir_;
};

}  // namespace transeg::testing

// Declares `const std::filesystem::path var` holding the sample-data root, or
// skips the current test with the reason when it is absent.
#define TRANSEG_REQUIRE_SAMPLE_DATA(var)                                       \
  const auto var##_opt_ = ::transeg::testing::SampleDataDir();                 \
  if (!var##_opt_) {                                                           \
    GTEST_SKIP() << "sample data not found: set TRANSEG_SAMPLE_DATA (default " \
                    "../shared/data from the repository root)";                \
  }                                                                            \
  const std::filesystem::path var = *var##_opt_

#endif  // TRANSEG_TESTS_TESTING_SAMPLE_DATA_H_
