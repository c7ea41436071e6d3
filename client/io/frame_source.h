// File: client/io/frame_source.h
//
// Where `transeg upload` and `transeg live` read frames from: a folder of
// JPEG/PNG files (sorted by name; frame i is the i-th file, sent byte for
// byte) or a video file (decoded with OpenCV, each frame re-encoded as JPEG
// at quality 95, which is deterministic, so a re-run produces the same bytes
// and resumes); `transeg live` also reads a camera.
#ifndef TRANSEG_CLIENT_IO_FRAME_SOURCE_H_
#define TRANSEG_CLIENT_IO_FRAME_SOURCE_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace transeg::client {

struct SourceFrame {
  int64_t index = 0;
  // Capture time, ns since the Unix epoch; 0 when unknown.
  int64_t capture_time_ns = 0;
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Number of frames, or -1 when unknown in advance.
  virtual int64_t size() const = 0;
  // Advances to the next frame and describes it; false at the end.
  virtual absl::StatusOr<bool> Next(SourceFrame* frame) = 0;
  // The encoded JPEG/PNG bytes of the current frame.
  // REQUIRES: the last Next() returned true.
  // Errors: NOT_FOUND / INTERNAL naming the file that cannot be read.
  virtual absl::StatusOr<std::string> ReadEncoded() = 0;
};

// A folder of *.jpg / *.jpeg / *.png (case-insensitive), or a video file.
// Errors: NOT_FOUND for a missing path; INVALID_ARGUMENT for a folder without
// frames or a file that is not a readable video.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(
    const std::filesystem::path& path);

// Camera `device` (cv::VideoCapture(device)): an endless source (size() is
// -1) of frames re-encoded as JPEG q95 like a video's, indices from 0.
// Errors: UNAVAILABLE when the camera cannot be opened.
absl::StatusOr<std::unique_ptr<FrameSource>> OpenCameraSource(int device);

// The frame files of a folder, sorted by name.
// Errors: NOT_FOUND when `dir` is not a directory.
absl::StatusOr<std::vector<std::filesystem::path>> ListFrameFiles(
    const std::filesystem::path& dir);

}  // namespace transeg::client

#endif  // TRANSEG_CLIENT_IO_FRAME_SOURCE_H_
