// File: tests/testing/test_images.h
//
// Deterministic encoded images for tests.
#ifndef TRANSEG_TESTS_TESTING_TEST_IMAGES_H_
#define TRANSEG_TESTS_TESTING_TEST_IMAGES_H_

#include <cstdint>
#include <string>

namespace transeg::testing {

// A PNG of uniform noise, width x height x 3, fully determined by `seed`
// (equal seeds give identical bytes; noise makes it ~3 bytes a pixel).
std::string NoisePng(int width, int height, uint64_t seed);

// An 8-bit grey PNG of width x height pixels, all `value` (a uniform label
// map when the value is a class id).
std::string GreyPng(int width, int height, int value);

// A baseline JPEG (quality 90) of the same noise as NoisePng.
std::string NoiseJpeg(int width, int height, uint64_t seed);

// Damaged copies of a baseline JPEG, as robots' uploads arrive when a
// write or a link is cut: the first `kept` bytes; and the headers alone
// (everything up to and including the SOS segment, no entropy-coded data,
// no EOI). Both look like JPEGs to a header check.
std::string CutJpeg(const std::string& jpeg, size_t kept);
std::string JpegHeadersOnly(const std::string& jpeg);

// `jpeg` with its SOF0 frame header patched to declare width x height
// (the entropy-coded data is left as it is).
std::string JpegDeclaring(std::string jpeg, int width, int height);

}  // namespace transeg::testing

#endif  // TRANSEG_TESTS_TESTING_TEST_IMAGES_H_
