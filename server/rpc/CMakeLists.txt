# The worker-stream reactor every streaming RPC whose responses come from a
# worker thread derives from (Propagate, SelectFrames, SegmentLive): the
# bounded queue, back-pressure, cancellation, the end and OnDone. A header.
transeg_cc_library(NAME transeg_server_worker_stream
  DEPS transeg_grpc_status transeg_server_ops absl::status absl::synchronization
       gRPC::grpc++)
# The two services and one reactor per streaming RPC: they translate proto
# <-> core types (proto_convert), call jobs and core, and stream. Propagate
# and SelectFrames are jobs (docs/jobs.md): propagation_job and
# selection_job are what a runner runs, job_stream_reactor what a call
# streams.
transeg_cc_library(NAME transeg_server_rpc
  SRCS
    get_frames_reactor.cc
    get_segmentation_reactor.cc
    job_stream_reactor.cc
    labelling_service.cc
    propagation_job.cc
    proto_convert.cc
    segment_live_reactor.cc
    segmentation_service.cc
    selection_job.cc
    submit_masks_reactor.cc
    upload_sequence_reactor.cc
  DEPS transeg_proto transeg_grpc_status transeg_server_worker_stream transeg_server_jobs transeg_server_job_runner transeg_server_models
       transeg_server_ops transeg_core_store transeg_core_data transeg_core_eval
       transeg_core_features transeg_core_vit transeg_core_propagation transeg_core_io
       transeg_core_util opencv_core opencv_imgproc
       absl::statusor absl::strings absl::synchronization absl::time gRPC::grpc++)
