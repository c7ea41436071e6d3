#include "tests/fuzz/fuzz_target.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <system_error>

namespace transeg::fuzz {

namespace {

// The scratch file's path, removed when the process exits normally.
struct ScratchFile {
  ScratchFile() {
    std::error_code ec;
    const std::filesystem::path dir =
        std::filesystem::is_directory("/dev/shm", ec)
            ? std::filesystem::path("/dev/shm")
            : std::filesystem::temp_directory_path(ec);
    // One name per process: libFuzzer's -fork/-jobs workers run side by side.
    path = dir / ("transeg-fuzz-" + std::to_string(::getpid()));
  }
  ~ScratchFile() {
    std::error_code ec;
    std::filesystem::remove(path, ec);
  }
  std::filesystem::path path;
};

}  // namespace

const std::filesystem::path& WriteScratchFile(const uint8_t* data,
                                              size_t size) {
  static const ScratchFile scratch;
  std::ofstream out(scratch.path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data),
            static_cast<std::streamsize>(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz harness: cannot write %s\n",
                 scratch.path.c_str());
    std::abort();
  }
  return scratch.path;
}

}  // namespace transeg::fuzz
