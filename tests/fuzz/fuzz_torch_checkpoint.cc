// Fuzz target: io::ReadTorchCheckpoint, a torch.save (.pth) zip archive:
// central directory, local headers, data.pkl's pickle, storages and strides.
// The reader takes a path, so each input goes through a scratch file.
#include "core/io/torch_checkpoint.h"
#include "tests/fuzz/fuzz_target.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::filesystem::path& path =
      transeg::fuzz::WriteScratchFile(data, size);
  // Both key rules: the automatic choice and an explicit key.
  transeg::io::ReadTorchCheckpoint(path).IgnoreError();
  transeg::io::ReadTorchCheckpoint(path,
                                   {.key = "teacher", .verify_crc = false})
      .IgnoreError();
  return 0;
}
