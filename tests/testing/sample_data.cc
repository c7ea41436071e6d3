#include "tests/testing/sample_data.h"

#include <cstdlib>
#include <string>

namespace transeg::testing {

std::optional<std::filesystem::path> SampleDataDir() {
  const char* env = std::getenv("TRANSEG_SAMPLE_DATA");
  std::filesystem::path dir = (env != nullptr && *env != '\0')
                                  ? std::filesystem::path(env)
                                  : std::filesystem::path("../shared/data");
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return std::nullopt;
  return std::filesystem::absolute(dir);
}

ScopedTempDir::ScopedTempDir() {
  absl::StatusOr<std::unique_ptr<TempDir>> dir =
      TempDir::Create("transeg_test_");
  if (!dir.ok())
    std::abort();  // A test machine without a writable /tmp is broken.
  dir_ = std::move(*dir);
}

}  // namespace transeg::testing
