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

}  // namespace transeg::testing

#endif  // TRANSEG_TESTS_TESTING_TEST_IMAGES_H_
