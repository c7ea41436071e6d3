find_package(ZLIB REQUIRED)  # crc32, inflate and deflate for the ZIP reader and writer
find_package(JPEG REQUIRED)  # checks a JPEG's data whole (image.cc)
transeg_cc_library(NAME transeg_core_io
  SRCS
    dtype.cc
    file.cc
    image.cc
    npy.cc
    pickle.cc
    random_access_file.cc
    safetensors.cc
    torch_checkpoint.cc
    zip_archive.cc
    zip_writer.cc
  DEPS transeg_core_util opencv_core opencv_imgcodecs opencv_imgproc absl::status absl::statusor absl::strings
    absl::str_format nlohmann_json::nlohmann_json ZLIB::ZLIB
  PRIVATE_DEPS JPEG::JPEG)
