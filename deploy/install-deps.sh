#!/usr/bin/env bash
# Installs every build and test dependency of transeg from Debian 12 packages.
# Idempotent: packages already present are skipped by apt; safe to run twice.
# Run as root (or through sudo) on Debian 12 (bookworm).
set -euo pipefail

packages=(
  build-essential cmake pkg-config ccache git
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
  libopencv-video-dev libopencv-videoio-dev libopencv-dnn-dev
  libeigen3-dev libabsl-dev prometheus-cpp-dev libsqlite3-dev libssl-dev
  # libpq: the PostgreSQL store (core/store/postgres_store.h); postgresql:
  # the real server its tests start (tests/testing/postgres_server.h, which
  # runs /usr/lib/postgresql/<version>/bin/initdb and postgres).
  libpq-dev postgresql
  nlohmann-json3-dev libpng-dev zlib1g-dev
  libgtest-dev libgmock-dev libbenchmark-dev python3-yaml
  # libjpeg: the JPEG data check (core/io/image.cc).
  libjpeg-dev
  # OpenBLAS-pthread becomes libblas.so.3 (Debian's alternatives), as it does
  # wherever Debian's numpy, scipy or torch is installed: the state users'
  # machines are in, so the suite runs in it; the reference BLAS stays for
  # shutdown_drain_test's second state (LD_LIBRARY_PATH).
  libopenblas0-pthread libblas3 liblapack3
  # libcurl: the S3 blob store's HTTP client and SigV4 signer
  # (core/store/s3_blob_store.cc).
  libcurl4-openssl-dev
  # The S3 server s3_blob_store_test starts (tests/testing/swift_server.h):
  # OpenStack Swift's code with its s3api, and memcached for tempauth. Not
  # swift-proxy, swift-object, ...: they add only the swift-*-server entry
  # scripts, init scripts, systemd units and cron jobs, which would start
  # system-wide daemons on install; the test runs Swift from python3-swift.
  # (memcached's package does start one on 127.0.0.1:11211 under systemd;
  # the test runs its own on a free port.)
  python3-swift memcached
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
    missing+=("$p")
done

if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages already installed"
  exit 0
fi

SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
