#!/usr/bin/env bash
# transeg-health against a real transeg-server on a unix socket: the exit
# codes the container HEALTHCHECK relies on (0 only for SERVING).
# Usage: health_probe_test.sh TRANSEG_SERVER TRANSEG_HEALTH
set -uo pipefail
server=$(realpath "$1")
probe=$(realpath "$2")
cd "$(dirname "$0")/../.."  # the repository root: tests/server/testdata
tmp=$(mktemp -d)
pid=""
cleanup() {
  if [[ -n $pid ]]; then kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
address="unix:$tmp/grpc.sock"
failures=0

# expect CODE DESCRIPTION PROBE-ARGS...: runs the probe, compares its exit code.
expect() {
  local want=$1 what=$2
  shift 2
  "$probe" "$@" >"$tmp/out" 2>&1
  local got=$?
  if [[ $got -ne $want ]]; then
    echo "FAIL: $what: exit $got, expected $want; output: $(cat "$tmp/out")"
    failures=$((failures + 1))
  else
    echo "ok: $what (exit $got): $(head -c 200 "$tmp/out")"
  fi
}

expect 1 "no server yet" --addr "$address" --timeout_seconds 1

# Only the labelling service, so that SegmentationService is unknown.
"$server" --listen "$address" --metrics_listen "" --data_dir "$tmp/data" \
  --services labelling 2>"$tmp/server.log" &
pid=$!
for _ in $(seq 1 240); do
  "$probe" --addr "$address" --timeout_seconds 1 >/dev/null 2>&1 && break
  sleep 0.25
done

expect 0 "whole server" --addr "$address"
expect 0 "enabled service" --addr "$address" \
  --service transeg.v1.LabellingService
expect 1 "service not enabled" --addr "$address" \
  --service transeg.v1.SegmentationService
expect 1 "unknown service" --addr "$address" --service no.such.Service
expect 1 "TLS against a plaintext server" --addr "$address" \
  --tls_ca /etc/ssl/certs/ca-certificates.crt --timeout_seconds 2
expect 2 "--tls_cert without --tls_key" --addr "$address" --tls_cert x
expect 2 "unreadable --tls_ca" --addr "$address" --tls_ca "$tmp/missing.pem"

kill -TERM "$pid"
wait "$pid"
status=$?
pid=""
if [[ $status -ne 0 ]]; then
  echo "FAIL: transeg-server exited $status on SIGTERM: $(cat "$tmp/server.log")"
  failures=$((failures + 1))
fi
expect 1 "server stopped" --addr "$address" --timeout_seconds 1

# TLS with client certificates and bearer tokens (the test certificates of
# tests/server/testdata, SAN localhost and 127.0.0.1): the probe needs the CA
# and a client certificate, and no token (health is exempt from auth).
certs=tests/server/testdata
"$server" --listen 127.0.0.1:0 --metrics_listen "" --data_dir "$tmp/tls-data" \
  --tls_cert $certs/server.pem --tls_key $certs/server.key \
  --tls_client_ca $certs/ca.pem --auth_config $certs/tokens.json \
  2>"$tmp/tls.log" &
pid=$!
port=""
for _ in $(seq 1 240); do
  port=$(sed -n 's/.*serving on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$tmp/tls.log" 2>/dev/null)
  [[ -n $port ]] && break
  sleep 0.25
done
if [[ -z $port ]]; then
  echo "FAIL: the TLS server did not start: $(cat "$tmp/tls.log")"
  exit 1
fi
tls_address="127.0.0.1:$port"
client_tls=(--tls_ca $certs/ca.pem --tls_cert $certs/client.pem
  --tls_key $certs/client.key)
expect 0 "mTLS" --addr "$tls_address" "${client_tls[@]}"
expect 0 "mTLS, server name override" --addr "$tls_address" \
  "${client_tls[@]}" --tls_server_name localhost
expect 1 "mTLS, wrong server name" --addr "$tls_address" \
  "${client_tls[@]}" --tls_server_name transeg.example --timeout_seconds 2
expect 1 "TLS without a client certificate" --addr "$tls_address" \
  --tls_ca $certs/ca.pem --timeout_seconds 2
expect 1 "server certificate from another CA" --addr "$tls_address" \
  --tls_ca $certs/other_ca.pem --tls_cert $certs/client.pem \
  --tls_key $certs/client.key --timeout_seconds 2
expect 1 "plaintext against TLS" --addr "$tls_address" --timeout_seconds 2

if [[ $failures -ne 0 ]]; then
  echo "$failures failures"
  exit 1
fi
echo "all passed"
