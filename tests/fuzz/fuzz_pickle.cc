// Fuzz target: io::ParsePickle, the pickle decoder behind .pth files, fed
// directly (inside a zip archive a mutated data.pkl rarely gets past the
// CRC check).
#include <string>

#include "core/io/pickle.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  transeg::io::ParsePickle(bytes).IgnoreError();
  return 0;
}
