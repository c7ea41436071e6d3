// File: tests/fuzz/fuzz_target.h
//
// What every fuzz_<x>.cc shares: the libFuzzer entry point's declaration
// and, for readers that only take a path, a per-process scratch file.
//
// Each fuzz_<x>.cc defines LLVMFuzzerTestOneInput and is linked twice
// (tests/fuzz/CMakeLists.txt): with libFuzzer (clang, -DTRANSEG_FUZZ=ON) to
// search for crashes, and with replay_main.cc (any compiler) so that ctest
// replays corpus/<x>/ in every build. A target returns 0 for every input:
// rejecting bad bytes with a Status is the expected outcome; only a crash,
// a sanitizer report, a hang or a leak is a finding.
#ifndef TRANSEG_TESTS_FUZZ_FUZZ_TARGET_H_
#define TRANSEG_TESTS_FUZZ_FUZZ_TARGET_H_

#include <cstddef>
#include <cstdint>
#include <filesystem>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace transeg::fuzz {

// Replaces the content of this process's scratch file (under /dev/shm when
// it exists, else the temp directory; removed at normal exit) with `data`
// and returns its path.
// Aborts when the file cannot be written: that is a broken harness, not a
// finding.
const std::filesystem::path& WriteScratchFile(const uint8_t* data, size_t size);

}  // namespace transeg::fuzz

#endif  // TRANSEG_TESTS_FUZZ_FUZZ_TARGET_H_
