#include "tests/testing/sample_data.h"

#include <unistd.h>

#include <cstdlib>
#include <random>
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
  std::string pattern =
      (std::filesystem::temp_directory_path() / "transeg_test_XXXXXX").string();
  char* made = ::mkdtemp(pattern.data());
  if (made == nullptr) std::abort();  // A test machine without /tmp is broken.
  path_ = made;
}

ScopedTempDir::~ScopedTempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

}  // namespace transeg::testing
