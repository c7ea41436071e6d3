// Fuzz target: io::ParseNpy, the .npy reader of the CLI's exchange files.
#include <string>

#include "core/io/npy.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  transeg::io::ParseNpy(bytes).IgnoreError();
  return 0;
}
