#!/bin/bash
# Entrypoint of the all-in-one Swift image (deploy/swift/Dockerfile): the
# proxy with the S3 API and one account, container and object server, all on
# one volume, for trying transeg's replicas in a cluster
# (deploy/k8s/try-in-cluster). One copy of every object: not for production.
#
# At every start it copies the configuration (SWIFT_CONF_SRC, default
# /etc/swift-aio) into SWIFT_RUN_DIR (default /tmp/swift), adds tempauth's
# one user from S3_ACCESS_KEY_ID (ACCOUNT:USER, the form tempauth's S3 keys
# take) and S3_SECRET_ACCESS_KEY, and builds the three rings there: one
# device, SWIFT_DATA_DIR/devices/d1 (default /srv/swift, the volume), one
# replica. The rings come out the same every time (same partition power,
# same single device, same hash prefix in /etc/swift/swift.conf), so objects
# written before a restart are found after it. Then it runs the four servers
# and memcached (tempauth needs a cache), exits as soon as one of them does
# (the kubelet restarts the pod), and stops them all on SIGTERM.
set -euo pipefail

conf_src=${SWIFT_CONF_SRC:-/etc/swift-aio}
data=${SWIFT_DATA_DIR:-/srv/swift}
run=${SWIFT_RUN_DIR:-/tmp/swift}
# 2^10 partitions: plenty for one device, and few directories.
part_power=${SWIFT_PART_POWER:-10}

die() { echo "swift-aio: $*" >&2; exit 2; }
[[ ${S3_ACCESS_KEY_ID:-} =~ ^([A-Za-z0-9-]+):([A-Za-z0-9-]+)$ ]] ||
  die "S3_ACCESS_KEY_ID must be ACCOUNT:USER of letters, digits and '-'" \
      "(tempauth's S3 access keys), e.g. transeg:transeg"
account=${BASH_REMATCH[1]}
user=${BASH_REMATCH[2]}
# The secret ends up in an INI file that Paste interpolates: no spaces,
# no '%'. `openssl rand -hex 20` gives such a key.
[[ ${S3_SECRET_ACCESS_KEY:-} =~ ^[A-Za-z0-9+/=._-]{16,}$ ]] ||
  die "S3_SECRET_ACCESS_KEY must be 16 or more of [A-Za-z0-9+/=._-]"

umask 077
rm -rf "$run"
mkdir -p "$run" "$data/devices/d1"
os_user=$(id -un)
for name in account container object proxy; do
  sed -e "s|@RUN@|$run|g" -e "s|@DATA@|$data|g" -e "s|@USER@|$os_user|g" \
    "$conf_src/$name-server.conf" >"$run/$name-server.conf"
done
printf 'user_%s_%s = %s .admin\n' "$account" "$user" "$S3_SECRET_ACCESS_KEY" \
  >>"$run/proxy-server.conf"

for name in account container object; do
  port=$(sed -n 's/^bind_port *= *//p' "$run/$name-server.conf")
  builder="$run/$name.builder"
  swift-ring-builder "$builder" create "$part_power" 1 1 >/dev/null
  swift-ring-builder "$builder" add "r1z1-127.0.0.1:$port/d1" 100 >/dev/null
  # Exit status 1 is a warning (e.g. nothing to move), 2 an error.
  swift-ring-builder "$builder" rebalance >/dev/null || (($? == 1))
done
echo "swift-aio: rings built in $run (2^$part_power partitions, device" \
  "$data/devices/d1); S3 user $account:$user"

# tempauth needs a cache: memcached on the proxy's memcache_servers address.
memcache=$(sed -n 's/^memcache_servers *= *//p' "$run/proxy-server.conf")
pids=()
stop() {
  kill -TERM "${pids[@]}" 2>/dev/null || true
  wait || true
}
trap 'echo "swift-aio: stopping"; stop; exit 0' TERM INT
memcached -l "${memcache%:*}" -p "${memcache##*:}" -U 0 -m 64 &
pids+=($!)
for name in account container object proxy; do
  # -v: log to the console (kubectl logs) as well as to syslog.
  "swift-$name-server" "$run/$name-server.conf" -v &
  pids+=($!)
done
status=0
wait -n || status=$?
echo "swift-aio: a server exited (status $status); stopping the others" >&2
stop
exit 1
