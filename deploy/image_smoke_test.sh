#!/usr/bin/env bash
# Builds the transeg image with a real Docker daemon and checks it running:
# ldd of the three binaries, health, a frame upload and the demo pipeline
# through the published port, the Prometheus families, the uid, the data
# volume, SIGTERM (docker stop), a restart that keeps the data, and a
# --read-only container on the same volume (as the StatefulSet runs it).
#
# Not in ctest or CI on purpose: CI has no Docker daemon, and a cold build
# compiles for 15-20 minutes on 2 cores. docs/deploy.md ("Building and
# checking the image") has the figures of the last run.
#
# Usage (from anywhere):
#   deploy/image_smoke_test.sh [--head] [--no-build] [--tag T] [--client FILE]
#       [--grpc-port P] [--metrics-port P] [--keep] [--bootstrap-base]
#       [--logs DIR]
#   --head            build a `git archive HEAD` export of the copied paths
#                     (uncommitted edits stay out) instead of the work tree
#   --no-build        check an image already built under --tag
#   --tag T           image tag (default transeg:0.1.0)
#   --client FILE     host transeg CLI used over the published port
#                     (default build/client/transeg; the image's own CLI
#                     is used too, through docker exec)
#   --grpc-port P, --metrics-port P   host ports published for 50051 and
#                     9464 (default 50071, 9471); the HEALTHCHECK keeps
#                     probing 50051 inside the container
#   --keep            leave the container and volume afterwards
#   --logs DIR        keep the build log and container logs in DIR
#   --bootstrap-base  when debian:12 / debian:12-slim are missing and cannot
#                     be pulled, make them with debootstrap + docker import
#                     (needs root, debootstrap and the Debian mirror)
# Environment: DOCKER (default: docker), TRANSEG_SAMPLE_DATA (default
# ../shared/data; the DAVIS blackswan frames are uploaded when present).
# Exit status: 0 all checks passed, 1 a check failed, 77 no Docker daemon.
set -uo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
docker=${DOCKER:-docker}
tag=transeg:0.1.0
client=$repo/build/client/transeg
grpc_port=50071
metrics_port=9471
build=1 head=0 keep=0 bootstrap=0 logs=""
while (($#)); do
  case $1 in
    --head) head=1 ;;
    --no-build) build=0 ;;
    --tag) tag=$2; shift ;;
    --client) client=$2; shift ;;
    --grpc-port) grpc_port=$2; shift ;;
    --metrics-port) metrics_port=$2; shift ;;
    --keep) keep=1 ;;
    --bootstrap-base) bootstrap=1 ;;
    --logs) logs=$2; shift ;;
    *) echo "unknown argument $1 (see the header of $0)" >&2; exit 2 ;;
  esac
  shift
done

if ! "$docker" info >/dev/null 2>&1; then
  echo "SKIP: no Docker daemon answers '$docker info' (start dockerd, or set DOCKER)"
  exit 77
fi

name=transeg-smoke
volume=transeg-smoke-data
work=$(mktemp -d)
passes=0
failures=0
cleanup() {
  if [[ -n $logs ]]; then
    mkdir -p "$logs"
    [[ -f $work/build.log ]] && cp "$work/build.log" "$logs/"
    for c in "$name" "$name-ro"; do
      "$docker" container inspect "$c" >/dev/null 2>&1 && "$docker" logs "$c" >"$logs/$c.log" 2>&1
    done
  fi
  if ((keep == 0)); then
    "$docker" rm -f "$name" "$name-ro" >/dev/null 2>&1
    "$docker" volume rm "$volume" >/dev/null 2>&1
  fi
  rm -rf "$work"
}
trap cleanup EXIT
check() {  # check DESCRIPTION COMMAND...: the command must succeed
  if "${@:2}"; then
    echo "ok   - $1"; passes=$((passes + 1))
  else
    echo "FAIL - $1"; failures=$((failures + 1))
  fi
}
finish() {
  echo "$passes passed, $failures failed"
  exit $((failures > 0))
}
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

# ---- Base images: Docker Hub's, or debootstrap'd ones (docs/deploy.md).
make_base() {
  local root=$work/rootfs
  debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >"$work/debootstrap.log" 2>&1 ||
    { echo "debootstrap failed: $(tail -3 "$work/debootstrap.log")"; return 1; }
  rm -f "$root/etc/apt/sources.list" "$root"/var/cache/apt/archives/*.deb
  rm -rf "$root"/var/lib/apt/lists/*
  cat >"$root/etc/apt/sources.list.d/debian.sources" <<'EOF'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://deb.debian.org/debian-security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  tar -C "$root" --numeric-owner -c . | "$docker" import - debian:12 >/dev/null || return 1
  # Slim: no documentation, manuals or translations, and dpkg told to leave
  # them out of every later package (what debian:12-slim does).
  cat >"$root/etc/dpkg/dpkg.cfg.d/docker" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF
  find "$root/usr/share/doc" -mindepth 1 -type f -not -name copyright -delete
  rm -rf "$root"/usr/share/{man,info,groff,lintian}/*
  find "$root/usr/share/locale" -mindepth 1 -maxdepth 1 -not -name locale.alias -exec rm -rf {} +
  tar -C "$root" --numeric-owner -c . | "$docker" import - debian:12-slim >/dev/null
}
if ((build)); then
  for base in debian:12 debian:12-slim; do
    "$docker" image inspect "$base" >/dev/null 2>&1 || "$docker" pull -q "$base" >/dev/null 2>&1 ||
      missing_base=1
  done
  if [[ -n ${missing_base:-} ]]; then
    if ((bootstrap)); then
      echo "making debian:12 and debian:12-slim with debootstrap"
      make_base || { echo "FAIL - could not make the base images"; exit 1; }
    else
      echo "FAIL - debian:12 / debian:12-slim are not here and cannot be pulled (try --bootstrap-base)"
      exit 1
    fi
  fi
fi

# ---- Build.
if ((build)); then
  context=$repo
  if ((head)); then
    context=$work/context
    mkdir -p "$context"
    git -C "$repo" archive HEAD CMakeLists.txt cmake proto core server client deploy .dockerignore |
      tar -x -C "$context"
  fi
  echo "building $tag from $context (log: $work/build.log, printed on failure)"
  start=$(now)
  DOCKER_BUILDKIT=1 "$docker" build --progress=plain --network host \
    -f "$context/deploy/Dockerfile" -t "$tag" "$context" >"$work/build.log" 2>&1
  rc=$?
  echo "build: exit $rc after $(since "$start") s"
  if ((rc != 0)); then
    tail -40 "$work/build.log"
    echo "FAIL - docker build"
    exit 1
  fi
fi
check "image $tag exists" bash -c '"$1" image inspect "$2" >/dev/null' _ "$docker" "$tag"
echo "image size: $("$docker" image inspect --format '{{.Size}}' "$tag" | awk '{ printf "%.0f MB", $1 / 1e6 }')"

# ---- Static checks inside the image.
ldd_out=$("$docker" run --rm --entrypoint sh "$tag" -c \
  'for b in transeg-server transeg-health transeg; do ldd /usr/local/bin/$b; done' 2>&1)
check "ldd: every library of the three binaries resolves" \
  bash -c '! grep -q "not found" <<<"$1" && grep -q libgrpc <<<"$1"' _ "$ldd_out"
check "image runs as 10001:10001" \
  test "$("$docker" image inspect --format '{{.Config.User}}' "$tag")" = 10001:10001

# ---- Run it.
for port in "$grpc_port" "$metrics_port"; do
  if ss -ltn "( sport = :$port )" | grep -q LISTEN; then
    echo "FAIL - host port $port is taken (pick another with --grpc-port/--metrics-port)"
    exit 1
  fi
done
"$docker" rm -f "$name" "$name-ro" >/dev/null 2>&1
"$docker" volume rm "$volume" >/dev/null 2>&1
wait_healthy() {  # wait_healthy CONTAINER: prints seconds, fails after 120 s
  local start status
  start=$(now)
  for _ in $(seq 240); do
    status=$("$docker" inspect --format '{{.State.Health.Status}}' "$1" 2>/dev/null)
    [[ $status == healthy ]] && { since "$start"; return 0; }
    [[ $("$docker" inspect --format '{{.State.Running}}' "$1") == true ]] || break
    sleep 0.5
  done
  echo "not healthy ($status); logs:" >&2
  "$docker" logs --tail 20 "$1" >&2
  return 1
}
"$docker" run -d --name "$name" -p "127.0.0.1:$grpc_port:50051" -p "127.0.0.1:$metrics_port:9464" \
  -v "$volume:/var/lib/transeg" "$tag" >/dev/null
check "container starts" test $? -eq 0
if t=$(wait_healthy "$name"); then
  check "HEALTHCHECK (transeg-health) turns healthy" true
  echo "time to healthy: $t s (the first probe runs one --interval, 15 s, after start)"
else
  check "HEALTHCHECK (transeg-health) turns healthy" false
  finish
fi
server=127.0.0.1:$grpc_port
check "server process runs as uid 10001" \
  bash -c '"$1" exec "$2" grep -qE "^Uid:\s+10001\s" /proc/1/status' _ "$docker" "$name"
check "server is PID 1" \
  test "$("$docker" exec "$name" cat /proc/1/comm)" = transeg-server
data=${TRANSEG_SAMPLE_DATA:-$repo/../shared/data}/davis2016/JPEGImages/480p/blackswan
if [[ ! -x $client ]]; then
  echo "note: no host client at $client; the image's own transeg is used for uploads"
  client=""
fi
upload_client() {  # the host CLI, or the image's CLI with the frames mounted
  if [[ -n $client ]]; then
    "$client" "$@" --server "$server"
  else
    "$docker" run --rm --network host -v "$data:/frames:ro" -v "$work:/work" --entrypoint transeg "$tag" \
      "${@/#$data/\/frames}" --server "$server"
  fi
}
if [[ -d $data ]]; then
  out=$(upload_client upload "$data" --sequence blackswan --no-progress 2>&1)
  check "upload of 50 DAVIS frames over the published port" \
    grep -q "50 frames stored, 854x480; this run sent 50 frames" <<<"$out"
else
  echo "note: no sample data at $data; only the demo's synthetic frames are uploaded"
fi
start=$(now)
if [[ -n $client ]]; then
  out=$("$client" demo --server "$server" --no-davis --frames 8 --width 240 --height 160 \
    --budget 2 --no-progress --out "$work/demo" 2>&1)
else
  out=$("$docker" run --rm --network host -v "$work:/work" --entrypoint transeg "$tag" demo \
    --server "$server" --no-davis --frames 8 --width 240 --height 160 --budget 2 \
    --no-progress --out /work/demo 2>&1)
fi
rc=$?
check "demo (upload, SelectFrames, SubmitMasks, Propagate, Score) against the container" test $rc -eq 0
((rc == 0)) || tail -5 <<<"$out"
echo "demo: $(since "$start") s; $(grep -m1 -E 'mIoU' <<<"$out")"
out=$("$docker" exec "$name" transeg sequences --server 127.0.0.1:50051 2>&1)
echo "$out" | sed 's/^/  | /'
check "the image's own CLI lists the demo's sequence (docker exec)" \
  grep -Eq "^demo-[^ ]+ +8 +240x160 " <<<"$out"
if [[ -d $data ]]; then
  check "... and blackswan, 50 frames" grep -Eq "^blackswan +50 +854x480 " <<<"$out"
fi
metrics=$(curl -s -m 5 "http://127.0.0.1:$metrics_port/metrics")
families=$(grep -E '^# TYPE transeg_' <<<"$metrics" | wc -l)
check "metrics endpoint serves transeg_ families ($families)" test "$families" -gt 0
check "the store lies in the volume" \
  bash -c '"$1" run --rm -v "$2:/d" --entrypoint sh "$3" -c "test -n \"\$(ls -A /d)\""' _ \
  "$docker" "$volume" "$tag"
check "the volume is owned by 10001" \
  test "$("$docker" run --rm -v "$volume:/d" --entrypoint stat "$tag" -c %u /d)" = 10001
before=$("$docker" exec "$name" transeg sequences --server 127.0.0.1:50051 2>&1)

# ---- SIGTERM: docker stop waits 10 s before SIGKILL; a handled TERM is quicker.
start=$(now)
"$docker" stop "$name" >/dev/null
stop_s=$(since "$start")
echo "docker stop: $stop_s s"
check "docker stop returns before the 10 s SIGKILL" awk -v s="$stop_s" 'BEGIN { exit !(s < 9) }'
check "exit code 0 after SIGTERM" test "$("$docker" inspect --format '{{.State.ExitCode}}' "$name")" = 0

# ---- Restart: the same container, then a --read-only one on the same volume.
"$docker" start "$name" >/dev/null
if t=$(wait_healthy "$name"); then
  echo "restart to healthy: $t s"
  after=$("$docker" exec "$name" transeg sequences --server 127.0.0.1:50051 2>&1)
  check "a restart keeps the stored sequences" test "$before" = "$after"
else
  check "restarted container turns healthy" false
fi
[[ -n $logs ]] && mkdir -p "$logs" && "$docker" logs "$name" >"$logs/$name.log" 2>&1
"$docker" rm -f "$name" >/dev/null
"$docker" run -d --name "$name-ro" --read-only --tmpfs /tmp -p "127.0.0.1:$grpc_port:50051" \
  -v "$volume:/var/lib/transeg" "$tag" >/dev/null
if t=$(wait_healthy "$name-ro"); then
  after=$("$docker" exec "$name-ro" transeg sequences --server 127.0.0.1:50051 2>&1)
  check "--read-only root (readOnlyRootFilesystem) serves the same store" test "$before" = "$after"
else
  check "--read-only container turns healthy" false
fi
"$docker" stop "$name-ro" >/dev/null
finish
