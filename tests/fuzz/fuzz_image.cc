// Fuzz target: io::DecodeImage, which every uploaded frame goes through
// (format sniffing, then OpenCV's JPEG/PNG decoders).
#include <string_view>

#include "core/io/image.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  transeg::io::DecodeImage(
      std::string_view(reinterpret_cast<const char*>(data), size))
      .IgnoreError();
  return 0;
}
