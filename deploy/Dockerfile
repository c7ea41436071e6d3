# transeg-server image. Build from the repository root (the build context must
# hold the sources; .dockerignore keeps build trees and .git out), with
# BuildKit (the default from Docker 23; 20.10's legacy builder refuses
# RUN --mount):
#   DOCKER_BUILDKIT=1 docker build -f deploy/Dockerfile -t transeg:0.1.0 .
# deploy/image_smoke_test.sh builds it and checks the running container.
# docs/deploy.md explains running it; tests/deploy/validate_manifests.py
# checks this file (COPY sources, runtime packages) without a Docker daemon.
# No `# syntax=` line on purpose: it makes BuildKit pull the frontend image
# docker/dockerfile from Docker Hub before anything else, and fails where
# Docker Hub cannot be reached. The frontend built into Docker >= 20.10
# already knows `RUN --mount=type=cache` (checked with 20.10.24).

# ---- Stage 1: build on full Debian 12 with the project's own dependency list.
FROM debian:12 AS build
COPY deploy/install-deps.sh /src/deploy/install-deps.sh
RUN /src/deploy/install-deps.sh && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY CMakeLists.txt ./
COPY cmake cmake
COPY proto proto
COPY core core
COPY server server
COPY client client
# -march=native would tie the image to the build host's CPU; pass
# --build-arg TRANSEG_NATIVE=ON only when the image runs on that CPU model.
ARG TRANSEG_NATIVE=OFF
RUN --mount=type=cache,target=/root/.cache/ccache \
    cmake -S /src -B /src/build -DCMAKE_BUILD_TYPE=Release \
      -DTRANSEG_BUILD_TESTS=OFF -DTRANSEG_BUILD_BENCHMARKS=OFF \
      -DTRANSEG_NATIVE=${TRANSEG_NATIVE} \
 && cmake --build /src/build -j"$(nproc)" \
      --target transeg-server transeg-health transeg \
 && strip /src/build/server/transeg-server /src/build/server/transeg-health \
      /src/build/client/transeg

# ---- Stage 2: the shared libraries those three binaries link, nothing else.
FROM debian:12-slim AS runtime
# One package per directly linked library (readelf NEEDED), no -dev packages;
# apt brings their own dependencies.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libabsl20220623 \
      libcurl4 \
      libgrpc++1.51 \
      libgrpc29 \
      libjpeg62-turbo \
      libopencv-core406 \
      libopencv-dnn406 \
      libopencv-imgcodecs406 \
      libopencv-imgproc406 \
      libopencv-video406 \
      libopencv-videoio406 \
      libpng16-16 \
      libpq5 \
      libprometheus-cpp-core1.0 \
      libprotobuf32 \
      libsqlite3-0 \
      libssl3 \
      libstdc++6 \
      zlib1g \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 transeg \
 && useradd --system --uid 10001 --gid 10001 --no-create-home \
      --home-dir /var/lib/transeg --shell /usr/sbin/nologin transeg \
 && install -d -o 10001 -g 10001 -m 0750 /var/lib/transeg
COPY --from=build /src/build/server/transeg-server /usr/local/bin/
COPY --from=build /src/build/server/transeg-health /usr/local/bin/
COPY --from=build /src/build/client/transeg /usr/local/bin/
USER 10001:10001
WORKDIR /var/lib/transeg
VOLUME /var/lib/transeg
EXPOSE 50051 9464
# Docker has no gRPC probe: transeg-health calls grpc.health.v1.Health/Check
# ("" = the whole server) and exits 0 only on SERVING.
HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
  CMD ["transeg-health", "--addr", "127.0.0.1:50051", "--timeout_seconds", "3"]
# transeg-server is PID 1 on purpose: it installs handlers for SIGTERM,
# SIGINT and SIGHUP (server/ops/signal_watcher.h), which reach PID 1 (the kernel
# drops only the signals left at their default action there), and it spawns
# no children to reap. Arguments after the image name are appended (later flags win).
ENTRYPOINT ["transeg-server", "--listen", "0.0.0.0:50051", \
            "--metrics_listen", "0.0.0.0:9464", "--data_dir", "/var/lib/transeg"]
