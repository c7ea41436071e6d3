transeg_cc_library(NAME transeg_core_selection
  SRCS
    descriptors.cc
    fps.cc
    frame_indices.cc
    student_soft_labels.cc
    propagation_keyframes.cc
    sequence_selection.cc
    students.cc
  DEPS transeg_core_sde transeg_core_features transeg_core_propagation transeg_core_io transeg_core_nn transeg_core_util opencv_core opencv_imgproc
       absl::status absl::statusor absl::strings absl::span Threads::Threads)
