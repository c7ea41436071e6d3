# Files in and out of the CLI, no gRPC: frame sources (folders, videos,
# cameras), annotation formats (CVAT, colour PNGs), folders and ZIPs, the
# demo's HTML report, the progress bar.
transeg_cc_library(NAME transeg_client_io
  SRCS annotation_formats.cc demo_report.cc file_tree.cc frame_source.cc progress_bar.cc
  DEPS transeg_proto transeg_core_data transeg_core_eval transeg_core_io transeg_core_util
       absl::status absl::statusor absl::strings absl::str_format opencv_core opencv_imgcodecs
       opencv_imgproc opencv_videoio nlohmann_json::nlohmann_json)
