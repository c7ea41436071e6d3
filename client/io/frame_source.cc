#include "client/io/frame_source.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/io/file.h"
#include "core/util/status_macros.h"
#include "opencv2/imgcodecs.hpp"
#include "opencv2/videoio.hpp"

namespace transeg::client {
namespace {

bool IsFrameFile(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) {
    return static_cast<char>(std::tolower(c));
  });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png";
}

class FolderSource final : public FrameSource {
 public:
  explicit FolderSource(std::vector<std::filesystem::path> files)
      : files_(std::move(files)) {}
  int64_t size() const override { return static_cast<int64_t>(files_.size()); }

  absl::StatusOr<bool> Next(SourceFrame* frame) override {
    if (next_ == files_.size()) return false;
    current_ = next_++;
    frame->index = static_cast<int64_t>(current_);
    frame->capture_time_ns = 0;
    return true;
  }

  absl::StatusOr<std::string> ReadEncoded() override {
    return io::ReadFileBytes(files_[current_]);
  }

 private:
  const std::vector<std::filesystem::path> files_;
  size_t next_ = 0;
  size_t current_ = 0;
};

class VideoSource final : public FrameSource {
 public:
  // `path` names the source in errors. A camera has no frame count.
  VideoSource(std::unique_ptr<cv::VideoCapture> capture,
              std::filesystem::path path, bool camera = false)
      : capture_(std::move(capture)), path_(std::move(path)) {
    const double count = camera ? -1 : capture_->get(cv::CAP_PROP_FRAME_COUNT);
    size_ = count > 0 ? static_cast<int64_t>(count) : -1;
  }
  int64_t size() const override { return size_; }

  absl::StatusOr<bool> Next(SourceFrame* frame) override {
    // Frames must be decoded in order even when they are skipped.
    if (!capture_->read(image_) || image_.empty()) return false;
    frame->index = index_++;
    // Position in the video, as a capture time relative to its start.
    frame->capture_time_ns =
        static_cast<int64_t>(capture_->get(cv::CAP_PROP_POS_MSEC) * 1e6);
    return true;
  }

  absl::StatusOr<std::string> ReadEncoded() override {
    std::vector<uchar> buffer;
    if (!cv::imencode(".jpg", image_, buffer, {cv::IMWRITE_JPEG_QUALITY, 95})) {
      return absl::InternalError(
          absl::StrCat(path_.string(), ": cannot encode frame ", index_ - 1));
    }
    return std::string(buffer.begin(), buffer.end());
  }

 private:
  std::unique_ptr<cv::VideoCapture> capture_;
  const std::filesystem::path path_;
  int64_t size_ = -1;
  int64_t index_ = 0;
  cv::Mat image_;
};

}  // namespace

absl::StatusOr<std::vector<std::filesystem::path>> ListFrameFiles(
    const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrCat(dir.string(), ": not a directory"));
  }
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() && IsFrameFile(entry.path()))
      files.push_back(entry.path());
  }
  if (ec)
    return absl::InternalError(absl::StrCat(dir.string(), ": ", ec.message()));
  std::sort(files.begin(), files.end());
  return files;
}

absl::StatusOr<std::unique_ptr<FrameSource>> OpenCameraSource(int device) {
  auto capture = std::make_unique<cv::VideoCapture>();
  const std::string name = absl::StrCat("camera ", device);
  try {
    capture->open(device, cv::CAP_ANY);
  } catch (const cv::Exception& e) {
    return absl::UnavailableError(absl::StrCat(name, ": ", e.what()));
  }
  if (!capture->isOpened()) {
    return absl::UnavailableError(absl::StrCat(name, " cannot be opened"));
  }
  return std::make_unique<VideoSource>(std::move(capture), name,
                                       /*camera=*/true);
}

absl::StatusOr<std::unique_ptr<FrameSource>> OpenFrameSource(
    const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(
        absl::StrCat(path.string(), ": no such file or directory"));
  }
  if (std::filesystem::is_directory(path, ec)) {
    TRANSEG_ASSIGN_OR_RETURN(std::vector<std::filesystem::path> files,
                             ListFrameFiles(path));
    if (files.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path.string(), ": holds no .jpg, .jpeg or .png frames"));
    }
    return std::make_unique<FolderSource>(std::move(files));
  }
  auto capture = std::make_unique<cv::VideoCapture>();
  try {
    capture->open(path.string(), cv::CAP_ANY);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path.string(), ": ", e.what()));
  }
  if (!capture->isOpened()) {
    return absl::InvalidArgumentError(absl::StrCat(
        path.string(), ": not a folder of frames nor a readable video"));
  }
  return std::make_unique<VideoSource>(std::move(capture), path);
}

}  // namespace transeg::client
