#!/usr/bin/env bash
# The whole labelling loop over gRPC on loopback, with TLS and bearer tokens,
# driven by three clients in different roles:
#   robot      uploads DAVIS blackswan;
#   annotator  fetches the picks (ADS), "annotates" them from the DAVIS
#              ground truth, pushes the masks and the ground truth;
#   ci         propagates on the server and scores the stored results.
# Then: the same loop in embedded mode gives byte-identical files; every
# role is refused what it may not call; each bad input gets its code and a
# message, and the server keeps serving; the metrics count the errors.
# Usage: roles_loop_e2e_test.sh TRANSEG TRANSEG_SERVER (from the repo root).
set -uo pipefail
transeg=$1
server=$2
certs=tests/server/testdata
source "$(dirname "$0")/e2e_lib.sh"
frames=$data/davis2016/JPEGImages/480p/blackswan
truth=$data/davis2016/Annotations/480p/blackswan

# A TLS server with the test tokens; 200 kB frames at most (DAVIS frames are
# ~70 kB) so an oversized frame is cheap to make.
"$server" --listen 127.0.0.1:0 --metrics_listen 127.0.0.1:0 --data_dir "$work/remote" \
  --tls_cert "$certs/server.pem" --tls_key "$certs/server.key" \
  --auth_config "$certs/tokens.json" --max_frame_bytes 200000 2>"$work/server.log" &
server_pid=$!
for _ in $(seq 100); do grep -q "serving on" "$work/server.log" && break; sleep 0.1; done
port=$(sed -n 's/.*serving on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$work/server.log")
metrics_port=$(sed -n 's/.*(metrics port \([0-9]*\)).*/\1/p' "$work/server.log")
check "server started with TLS and tokens" test -n "$port"
tls=(--server "127.0.0.1:$port" --tls-ca "$certs/ca.pem")
robot=("${tls[@]}" --token robot-token-7)
annotator=("${tls[@]}" --token annotator-token-ann)
ci=("${tls[@]}" --token ci-token-nightly)
admin=("${tls[@]}" --token admin-token-ops)

# --- robot: upload ---------------------------------------------------------
out=$("$transeg" upload "$frames" --sequence blackswan --no-progress "${robot[@]}")
check "robot uploads 50 frames" grep -q "this run sent 50 frames" <<<"$out"
refused "no token is UNAUTHENTICATED" UNAUTHENTICATED "" \
  "$transeg" sequences "${tls[@]}"
refused "an unknown token is UNAUTHENTICATED" UNAUTHENTICATED "" \
  "$transeg" sequences "${tls[@]}" --token not-a-token
refused "robot may not fetch picks" PERMISSION_DENIED "SelectFrames" \
  "$transeg" picks --sequence blackswan --budget 3 --out "$work/robot_picks" \
  --no-progress "${robot[@]}"

# --- annotator: picks, masks, ground truth -----------------------------------
# The loop of one deployment; run once against the TLS server and once
# embedded, writing under $1.
annotate() {  # annotate OUT CONNECTION...
  local out=$1; shift
  "$transeg" picks --sequence blackswan --budget 3 --out "$out/picks" --no-progress "$@" \
    >"$out/picks.txt" || return 1
  # The simulated annotator draws exactly the ground truth of each pick.
  mkdir -p "$out/drawn"
  local index
  for index in $(sed -n 's/.*"index": *\([0-9]*\).*/\1/p' "$out/picks/manifest.json"); do
    cp "$truth/$(printf %05d "$index").png" "$out/drawn/"
  done
  "$transeg" push-masks "$out/drawn" --sequence blackswan --ontology davis \
    --annotator sim --no-progress "$@" >"$out/push.txt" || return 1
  "$transeg" push-masks "$truth" --sequence blackswan --ontology davis \
    --kind ground-truth --annotator sim --no-progress "$@" >"$out/truth.txt"
}
propagate_and_score() {  # propagate_and_score OUT CONNECTION...
  local out=$1; shift
  "$transeg" propagate --sequence blackswan --mode bidirectional --out "$out/results" \
    --no-progress "$@" >"$out/propagate.txt" || return 1
  "$transeg" score --sequence blackswan --metric jf --ontology davis \
    --json "$out/score.json" "$@" >"$out/score.txt"
}
mkdir -p "$work/r" "$work/e"
check "annotator fetches picks and pushes masks and ground truth" \
  annotate "$work/r" "${annotator[@]}"
check "picks: 3 frames and a manifest" \
  test "$(ls "$work/r/picks/blackswan" | wc -l)" -eq 3 -a -f "$work/r/picks/manifest.json"
first=$(ls "$work/r/picks/blackswan" | head -1)
check "the picked frames are the stored bytes" \
  cmp -s "$work/r/picks/blackswan/$first" "$frames/$(printf %05d $((10#${first%.*}))).jpg"
refused "annotator may not score" PERMISSION_DENIED "Score" \
  "$transeg" score --sequence blackswan --metric jf "${annotator[@]}"

# --- ci: propagate on the server, score ------------------------------------
check "ci propagates and scores" propagate_and_score "$work/r" "${ci[@]}"
check "ci downloads one label PNG per frame" test "$(ls "$work/r/results/labels" | wc -l)" -eq 50
check "J&F of the stored results is above 0.85" \
  bash -c "awk '/^J&F/ { exit !(\$2 > 0.85) }' '$work/r/score.txt'"
echo "     (remote: $(head -1 "$work/r/score.txt"))"
refused "ci may not push masks" PERMISSION_DENIED "SubmitMasks" \
  "$transeg" push-masks "$truth" --sequence blackswan --ontology davis --no-progress "${ci[@]}"
refused "ci may not upload" PERMISSION_DENIED "may not call" \
  "$transeg" upload "$frames" --sequence other --no-progress "${ci[@]}"

# --- the same loop embedded: byte-identical outputs --------------------------
embedded=(--data-dir "$work/embedded")
"$transeg" upload "$frames" --sequence blackswan --no-progress "${embedded[@]}" >/dev/null
embedded_loop() {
  annotate "$work/e" "${embedded[@]}" && propagate_and_score "$work/e" "${embedded[@]}"
}
check "embedded loop runs" embedded_loop
check "picks are byte-identical remote and embedded" diff -r "$work/r/picks" "$work/e/picks"
check "results are byte-identical remote and embedded" diff -r "$work/r/results" "$work/e/results"
check "scores are byte-identical remote and embedded" cmp -s "$work/r/score.json" "$work/e/score.json"

# --- bad inputs: precise codes, and the server keeps serving ------------------
mkdir -p "$work/bad/size" "$work/bad/class" "$work/bad/range"
"$transeg" upload "$data/davis2016/JPEGImages/480p/cows" --sequence cows --no-progress \
  "${robot[@]}" >/dev/null
# A mask of another size: the cows ground truth is 854x480 too, so use a
# RELLIS label (1920x1200).
cp "$data/rellis3d/00000/pylon_camera_node_label_id/$(ls "$data/rellis3d/00000/pylon_camera_node_label_id" | head -1)" \
  "$work/bad/size/00003.png"
refused "a mask of the wrong size is INVALID_ARGUMENT naming the frame" INVALID_ARGUMENT "blackswan/3" \
  "$transeg" push-masks "$work/bad/size" --sequence blackswan --ontology rellis --no-progress "${annotator[@]}"
# An id that is no class of RELLIS-3D (raw ids skip 2): a grey 854x480 PNG
# of 2s, written with the standard library only.
/usr/bin/python3 - "$work/bad/class/00004.png" <<'PY'
import struct, sys, zlib
w, h = 854, 480
def chunk(kind, body):
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
rows = b"".join(b"\0" + bytes([2]) * w for _ in range(h))
png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
       + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))
open(sys.argv[1], "wb").write(png)
PY
# The client checks the ids before sending (the server's own check of the
# same rule is in tests/server/labelling_service_test.cc).
refused "a class id outside the ontology is INVALID_ARGUMENT" INVALID_ARGUMENT "00004.png: id 2 is no class" \
  "$transeg" push-masks "$work/bad/class" --sequence blackswan --ontology rellis --no-progress "${annotator[@]}"
refused "an unknown sequence is NOT_FOUND" NOT_FOUND "ghost" \
  "$transeg" push-masks "$work/r/drawn" --sequence ghost --ontology davis --no-progress "${annotator[@]}"
cp "$truth/00000.png" "$work/bad/range/00077.png"
refused "a frame index out of range is OUT_OF_RANGE" OUT_OF_RANGE "blackswan/77" \
  "$transeg" push-masks "$work/bad/range" --sequence blackswan --ontology davis --no-progress "${annotator[@]}"
refused "propagate before any mask is FAILED_PRECONDITION" FAILED_PRECONDITION "cows" \
  "$transeg" propagate --sequence cows --out "$work/bad/cows" --no-progress "${ci[@]}"
refused "propagate of an unknown sequence is NOT_FOUND" NOT_FOUND "ghost" \
  "$transeg" propagate --sequence ghost --out "$work/bad/ghost" --no-progress "${ci[@]}"
mkdir -p "$work/bad/big"
{ printf '\x89PNG\r\n\x1a\n'; head -c 400000 /dev/urandom; } >"$work/bad/big/00000.png"
refused "an oversized frame is RESOURCE_EXHAUSTED" RESOURCE_EXHAUSTED "" \
  "$transeg" upload "$work/bad/big" --sequence big --no-progress "${robot[@]}"
out=$("$transeg" sequences "${admin[@]}")
check "the server still serves after the bad inputs" grep -Eq "^blackswan +50 " <<<"$out"

# --- metrics: errors by code (calls refused by the token check never reach
# the RPC interceptor and are counted apart) ----------------------------------
exec 3<>"/dev/tcp/127.0.0.1/$metrics_port"
printf 'GET /metrics HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3
cat <&3 >"$work/metrics.txt"
exec 3<&-
check "metrics count refused tokens" \
  grep -q '^transeg_auth_rejections_total{code="PERMISSION_DENIED"} [1-9]' "$work/metrics.txt"
check "metrics count errors by code" \
  grep -q '^transeg_rpc_errors_total{code="FAILED_PRECONDITION",method="Propagate"' "$work/metrics.txt"
check "metrics count propagated frames" grep -q '^transeg_propagated_frames_total{mode="bidirectional"} 50' "$work/metrics.txt"

kill -TERM "$server_pid"; wait "$server_pid"
check "server exits 0 on SIGTERM" test $? -eq 0
server_pid=""
e2e_finish
