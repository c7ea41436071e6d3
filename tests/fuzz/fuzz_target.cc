#include "tests/fuzz/fuzz_target.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <system_error>

namespace transeg::fuzz {

const std::filesystem::path& WriteScratchFile(const uint8_t* data,
                                              size_t size) {
  // One name per process: libFuzzer's -fork/-jobs workers run side by side.
  static const std::filesystem::path path = [] {
    std::error_code ec;
    const std::filesystem::path dir =
        std::filesystem::is_directory("/dev/shm")
            ? std::filesystem::path("/dev/shm")
            : std::filesystem::temp_directory_path(ec);
    return dir / ("transeg-fuzz-" + std::to_string(::getpid()));
  }();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data),
            static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz harness: cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

}  // namespace transeg::fuzz
