// File: tests/core/io/corrupt_files.h
//
// What the weight-reader tests share: the fixture directory, the formulas its
// script (tests/testdata/io/make_fixtures.py) fills tensors with, and the
// truncation lengths the bad-input tests try.
#ifndef TRANSEG_TESTS_CORE_IO_CORRUPT_FILES_H_
#define TRANSEG_TESTS_CORE_IO_CORRUPT_FILES_H_

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace transeg::io::testing {

inline std::filesystem::path Fixture(const std::string& name) {
  return std::filesystem::path("tests/testdata/io") / name;
}

inline std::string FileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void WriteBytes(const std::filesystem::path& path,
                       const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// make_fixtures.py's value(): (((i * 37) % 101) - 50) / 16 + offset.
inline float FixtureValue(int64_t i, float offset = 0.0f) {
  return static_cast<float>(((i * 37) % 101) - 50) / 16.0f + offset;
}
// make_fixtures.py's integer(): ((i * 37) % 101) - 50.
inline float FixtureInteger(int64_t i) {
  return static_cast<float>(((i * 37) % 101) - 50);
}
// (i * 7) % 256 for uint8 tensors, i % 3 == 0 for bool tensors.
inline float FixtureByte(int64_t i) {
  return static_cast<float>((i * 7) % 256);
}
inline float FixtureBool(int64_t i) { return i % 3 == 0 ? 1.0f : 0.0f; }

inline std::vector<float> FixtureValues(int64_t count, float offset = 0.0f) {
  std::vector<float> values;
  for (int64_t i = 0; i < count; ++i) values.push_back(FixtureValue(i, offset));
  return values;
}

// Every length below min(size, 512), then every 7th up to size (exclusive).
inline std::vector<size_t> TruncationLengths(size_t size) {
  std::vector<size_t> lengths;
  for (size_t n = 0; n < size; n += n < 512 ? 1 : 7) lengths.push_back(n);
  return lengths;
}

}  // namespace transeg::io::testing

#endif  // TRANSEG_TESTS_CORE_IO_CORRUPT_FILES_H_
