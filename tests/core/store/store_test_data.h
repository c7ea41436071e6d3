// File: tests/core/store/store_test_data.h
//
// The uploads that the store tests build, shared by the SQLite-only tests,
// the backend-parameterized suites and the PostgreSQL tests.
#ifndef TRANSEG_TESTS_CORE_STORE_STORE_TEST_DATA_H_
#define TRANSEG_TESTS_CORE_STORE_STORE_TEST_DATA_H_

#include <cstdint>
#include <string>
#include <utility>

#include "core/store/store.h"
#include "tests/testing/test_images.h"

namespace transeg::store {

// A deterministic PNG of `width` x `height` whose pixels depend on `seed`.
inline std::string MakePng(int seed, int width = 32, int height = 24) {
  return testing::NoisePng(width, height, seed);
}

inline FrameUpload Frame(const std::string& sequence, int64_t index,
                         std::string bytes) {
  FrameUpload f;
  f.sequence_id = sequence;
  f.index = index;
  f.capture_time_ns = 1000 + index;
  f.camera_id = "front";
  f.encoded = std::move(bytes);
  return f;
}

inline MaskUpload Mask(const std::string& sequence, int64_t index,
                       std::string png, std::string author = "ann",
                       MaskKind kind = MaskKind::kAnnotation) {
  MaskUpload m;
  m.sequence_id = sequence;
  m.index = index;
  m.png = std::move(png);
  m.ontology = "rellis";
  m.author = std::move(author);
  m.kind = kind;
  return m;
}

inline PickRecord Pick(const std::string& sequence, int64_t index, int round,
                       int rank) {
  PickRecord p;
  p.sequence_id = sequence;
  p.index = index;
  p.round = round;
  p.rank = rank;
  p.diversity = 1.5 + rank;
  p.uncertainty = 0.25;
  p.score = p.diversity + 0.25;
  p.strategy = "diversity";
  p.batch = {index, index + 3};
  return p;
}

// KITTI's raw-data camera 2, in pixels.
inline constexpr CameraIntrinsics kKitti{721.5377, 721.5377, 609.5593, 172.854};

inline FrameUpload WithIntrinsics(FrameUpload frame,
                                  const CameraIntrinsics& k) {
  frame.intrinsics = k;
  return frame;
}

}  // namespace transeg::store

#endif  // TRANSEG_TESTS_CORE_STORE_STORE_TEST_DATA_H_
