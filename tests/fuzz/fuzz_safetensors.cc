// Fuzz target: io::ReadSafetensors (header JSON, offsets, dtype conversion).
// The reader takes a path, so each input goes through a scratch file.
#include "core/io/safetensors.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  transeg::io::ReadSafetensors(transeg::fuzz::WriteScratchFile(data, size))
      .IgnoreError();
  return 0;
}
