# transeg: labelling-selection and segmentation services for off-road robot
# video (OffRoadTranSeg). The link graph is the architecture
# (docs/architecture.md); each arrow is a target_link_libraries edge, and a
# target links only what stands below it:
#   transeg (client/main.cc) -> client_commands -> client_rpc -> client_io
#     client_commands: also core (the local commands' bodies call it)
#     client_rpc: also transeg_server (the embedded mode) and server_ops
#     client_io: wire messages (transeg_proto) for the demo report, no RPCs
#   transeg-server (server/main.cc) -> transeg_server (assembly, store_config)
#     server_rpc -> server_worker_stream -> server_ops
#     server_rpc -> server_jobs -> server_models   (jobs: no protobuf)
#     server_rpc -> server_job_runner -> core store (JobBoard)
#     server_rpc -> server_ops                     (auth, caps, telemetry)
#     transeg_server -> core_store_postgres (libpq), core_store_s3 (libcurl)
#   proto: transeg_proto (generated) and transeg_grpc_status, for both ends
#   core, one target per folder: io -> util; nn (Eigen); vit -> nn, io;
#     features -> vit; data -> io; eval -> data; propagation -> features,
#     data; sde -> util (OpenCV DNN); selection -> sde, propagation;
#     store -> util (SQLite); store_postgres, store_s3 -> store
# core/ never links gRPC or protobuf, nor do server_jobs and server_models.
cmake_minimum_required(VERSION 3.25)
project(transeg VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TRANSEG_BUILD_TESTS "Build unit, integration and e2e tests" ON)
option(TRANSEG_BUILD_BENCHMARKS "Build Google Benchmark programs" ON)
option(TRANSEG_WERROR "Treat compiler warnings as errors (CI)" ON)
option(TRANSEG_NATIVE "Optimise for the build machine's CPU (-march=native)" ON)

# ccache keyed on paths relative to the source tree, so that every fresh
# clone (CI builds one per run) hits the cache of the previous one.
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER
      env "CCACHE_BASEDIR=${CMAKE_SOURCE_DIR}" CCACHE_NOHASHDIR=1 "${CCACHE_PROGRAM}")
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(TransegTargets)
include(Sanitizers)

# Third-party dependencies, all from Debian 12 packages (deploy/install-deps.sh).
find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCVModules REQUIRED COMPONENTS core imgproc imgcodecs video videoio dnn)
find_package(SQLite3 REQUIRED)
find_package(CURL REQUIRED)  # S3 blob store (core/store/s3_blob_store.h)
find_package(PostgreSQL REQUIRED)  # libpq only (libpq-dev); no server headers
find_package(OpenSSL REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Protobuf REQUIRED)  # module mode: Debian's 3.21 has no config
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

if(TRANSEG_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
