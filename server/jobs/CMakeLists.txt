# Store + core work behind the RPCs, as plain functions over core types that
# the services and reactors call (no gRPC, no protobuf): frame selection over
# stored sequences, the stored frames and keyframes a Propagate run starts
# from, Score's pairs and stored sequences.
transeg_cc_library(NAME transeg_server_jobs
  SRCS frame_selection.cc stored_propagation.cc stored_scoring.cc
  DEPS transeg_server_models transeg_core_selection transeg_core_store
       transeg_core_features transeg_core_propagation transeg_core_eval transeg_core_data
       transeg_core_io transeg_core_util opencv_core absl::statusor absl::strings)

# Runs the JobBoard's jobs on this replica and follows any job's events.
transeg_cc_library(NAME transeg_server_job_runner
  SRCS job_runner.cc
  DEPS transeg_core_store absl::status absl::synchronization absl::time
  PRIVATE_DEPS transeg_core_util absl::strings)
