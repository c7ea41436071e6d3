# The wire API: generated protobuf + gRPC code, and grpc_status (the one
# mapping of absl::Status onto the wire's grpc::Status). Only server/ and
# client/ link them; core/ never does.
set(TRANSEG_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/transeg/v1/common.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/transeg/v1/labelling.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/transeg/v1/segmentation.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)

add_library(transeg_proto STATIC ${TRANSEG_PROTOS})
target_link_libraries(transeg_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
set(TRANSEG_PROTO_OUT "${CMAKE_CURRENT_BINARY_DIR}/gen")
file(MAKE_DIRECTORY "${TRANSEG_PROTO_OUT}")
target_include_directories(transeg_proto PUBLIC "${TRANSEG_PROTO_OUT}")

protobuf_generate(TARGET transeg_proto LANGUAGE cpp
  IMPORT_DIRS "${CMAKE_CURRENT_SOURCE_DIR}"
  PROTOC_OUT_DIR "${TRANSEG_PROTO_OUT}")
protobuf_generate(TARGET transeg_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS "${CMAKE_CURRENT_SOURCE_DIR}"
  PROTOC_OUT_DIR "${TRANSEG_PROTO_OUT}")

# absl::Status <-> grpc::Status, in exactly one place, for both ends of the
# wire (server/ and client/).
transeg_cc_library(NAME transeg_grpc_status
  SRCS grpc_status.cc
  DEPS absl::status gRPC::grpc++)
