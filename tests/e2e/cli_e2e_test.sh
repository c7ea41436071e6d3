#!/usr/bin/env bash
# End-to-end test of the `transeg` CLI and `transeg-server` binaries:
# embedded mode upload / resume / listing, errors and exit codes, then a
# separate server process over a unix socket with graceful shutdown and a
# restart. Usage: cli_e2e_test.sh TRANSEG TRANSEG_SERVER (run from the repo root).
set -uo pipefail
transeg=$1
server=$2
source "$(dirname "$0")/e2e_lib.sh"
frames=$data/davis2016/JPEGImages/480p/blackswan

# Embedded mode: a fresh data dir, a full upload, then a resume that sends nothing.
out=$("$transeg" upload "$frames" --sequence blackswan --data-dir "$work/store" --no-progress 2>"$work/err")
check "upload exits 0" test $? -eq 0
check "upload stores 50 new frames" grep -q "50 frames stored, 854x480; this run sent 50 frames" <<<"$out"
out=$("$transeg" upload "$frames" --sequence blackswan --data-dir "$work/store" --no-progress)
check "re-upload sends nothing" grep -q "this run sent 0 frames (0.0 MB), 0 newly stored, 50 already there" <<<"$out"
out=$("$transeg" sequences --data-dir "$work/store")
check "sequences lists blackswan" grep -Eq "^blackswan +50 +854x480 .* 0-49$" <<<"$out"

# Errors: one line on stderr, non-zero exit.
"$transeg" upload "$work/missing" --sequence x --data-dir "$work/store" >/dev/null 2>"$work/err"
rc=$?
check "missing folder exits 1" test $rc -eq 1
check "missing folder error is one line naming it" \
  bash -c "[[ \$(wc -l <'$work/err') -eq 1 ]] && grep -q 'NOT_FOUND: .*missing' '$work/err'"
"$transeg" upload "$frames" --sequense typo --data-dir "$work/store" >/dev/null 2>"$work/err"
check "unknown flag exits 2" test $? -eq 2
"$transeg" upload "$data/davis2016/JPEGImages/480p/cows" --sequence blackswan \
  --data-dir "$work/store" --no-progress >/dev/null 2>"$work/err"
check "another recording under the same name is refused" grep -q "ALREADY_EXISTS" "$work/err"

# Scoring: DAVIS J&F of the published OSVOS results, and mIoU of a label set against itself.
"$transeg" score --pred "$data/davis2016/osvos-results" --gt "$data/davis2016/Annotations/480p" \
  --metric jf --json "$work/jf.json" >"$work/jf.txt"
check "score jf exits 0" test $? -eq 0
check "score jf prints J&F" grep -Eq "^J&F 0\.[0-9]+" "$work/jf.txt"
check "score jf writes the contract's JSON" grep -q '"J&F"' "$work/jf.json"
rellis=$data/rellis3d/00000/pylon_camera_node_label_id
"$transeg" score --pred "$rellis" --gt "$rellis" --metric miou --ontology rellis \
  --json "$work/miou.json" >"$work/miou.txt"
check "score miou of GT against itself is 100" grep -q "^mIoU 100.00 over 10 present" "$work/miou.txt"
check "score miou JSON has per_class" grep -q '"per_class"' "$work/miou.json"
"$transeg" score --pred "$rellis" --gt "$rellis" --metric nope >/dev/null 2>&1
check "unknown metric exits 1" test $? -eq 1

# ViT features of a real frame with the committed mini checkpoint (patch 8).
"$transeg" features --model tests/testdata/vit/mini_full_checkpoint.pth \
  --image "$frames/00000.jpg" --resize 64x80 --attention --out "$work/features"
check "features exits 0" test $? -eq 0
check "patch_tokens.npy is [80, 64] float32" \
  grep -aq "'descr': '<f4', 'fortran_order': False, 'shape': (80, 64)" "$work/features/patch_tokens.npy"
check "attention.npy is [heads, 81, 81]" \
  grep -aq "'shape': (1, 81, 81)" "$work/features/attention.npy"
"$transeg" features --model "$frames/00000.jpg" --image "$frames/00000.jpg" --out "$work/f2" 2>"$work/err"
check "a non-weight file is a one-line error" bash -c "[[ \$(wc -l <'$work/err') -eq 1 ]]"

# Selection over the builtin descriptor of real frames: the default (eq. 2,
# the CLI contract) picks frame 0 first; --strategy propagation gives 4
# keyframes in frame order.
"$transeg" select --model builtin --frames "$frames" --budget 4 --json "$work/picks.json" >/dev/null
check "select exits 0" test $? -eq 0
check "select writes 4 picks starting at frame 0" \
  bash -c "tr -d ' \n' <'$work/picks.json' | grep -Eq '\"picks\":\[0,[0-9]+,[0-9]+,[0-9]+\]'"
"$transeg" select --model builtin --frames "$frames" --budget 4 --strategy propagation --json "$work/dp.json" >/dev/null
check "select (propagation) writes 4 ascending picks" \
  /usr/bin/python3 -c "import json,sys; p=json.load(open(sys.argv[1]))['picks']; sys.exit(not (len(p) == 4 and p == sorted(set(p))))" "$work/dp.json"
"$transeg" select --model builtin --frames "$frames" --budget 51 --json "$work/p2.json" 2>"$work/err"
check "a budget beyond the pool is INVALID_ARGUMENT" grep -q "INVALID_ARGUMENT" "$work/err"

# Propagation with the builtin extractor from the first and last masks, scored.
mkdir -p "$work/masks"
cp "$data/davis2016/Annotations/480p/blackswan/00000.png" "$data/davis2016/Annotations/480p/blackswan/00049.png" "$work/masks/"
"$transeg" propagate --frames "$frames" --masks "$work/masks" --out "$work/propagated" \
  --keyframes 0,49 --mode bidirectional >/dev/null
check "propagate exits 0" test $? -eq 0
check "propagate writes one label PNG per frame" test "$(ls "$work/propagated" | wc -l)" -eq 50
"$transeg" score --pred "$work/propagated" --gt "$data/davis2016/Annotations/480p/blackswan" \
  --metric jf >"$work/prop_jf.txt"
check "builtin bidirectional J&F on blackswan is above 0.9" \
  bash -c "awk '/^J&F/ { exit !(\$2 > 0.9) }' '$work/prop_jf.txt'"
"$transeg" propagate --frames "$frames" --masks "$work/masks" --out "$work/p2" --keyframes 0,60 2>"$work/err"
check "a keyframe outside the sequence is INVALID_ARGUMENT" grep -q "INVALID_ARGUMENT" "$work/err"

# A separate server process; upload over its socket; SIGTERM drains; restart keeps data.
sock="unix:$work/server.sock"
"$server" --listen "$sock" --metrics_listen "" --data_dir "$work/remote" 2>"$work/server.log" &
server_pid=$!
for _ in $(seq 50); do [[ -S $work/server.sock ]] && break; sleep 0.1; done
out=$("$transeg" upload "$frames" --sequence swan --server "$sock" --no-progress)
check "upload to a server process" grep -q "this run sent 50 frames" <<<"$out"
kill -TERM "$server_pid"
wait "$server_pid"
check "server exits 0 on SIGTERM" test $? -eq 0
check "server logged the drain" grep -q "draining" "$work/server.log"
"$server" --listen "$sock" --metrics_listen "" --data_dir "$work/remote" 2>>"$work/server.log" &
server_pid=$!
for _ in $(seq 50); do "$transeg" sequences --server "$sock" >/dev/null 2>&1 && break; sleep 0.1; done
out=$("$transeg" sequences --server "$sock")
check "frames survive a server restart" grep -Eq "^swan +50 " <<<"$out"
out=$("$transeg" upload "$frames" --sequence swan --server "$sock" --no-progress)
check "re-upload after restart sends nothing" grep -q "this run sent 0 frames" <<<"$out"
kill -TERM "$server_pid"; wait "$server_pid"; server_pid=""

# SIGTERM to a CLI command drains its embedded server (whatever threads the
# libraries started): the upload in flight is stored whole or not acked, the
# CLI exits 128 + 15, and the same command then resumes and completes.
cows=$data/davis2016/JPEGImages/480p/cows
"$transeg" upload "$cows" --sequence cows --data-dir "$work/embedded" --no-progress \
  >"$work/cut.out" 2>"$work/cut.err" &
cli_pid=$!
for _ in $(seq 100); do [[ -f $work/embedded/transeg.db ]] && break; sleep 0.05; done
sleep 0.3
kill -TERM "$cli_pid"
wait "$cli_pid"
check "the CLI exits 143 on SIGTERM" test $? -eq 143
check "the CLI drained its embedded server" grep -q "draining the embedded server" "$work/cut.err"
out=$("$transeg" upload "$cows" --sequence cows --data-dir "$work/embedded" --no-progress)
check "the cut upload resumes to all 104 frames" grep -q "cows: 104 frames stored" <<<"$out"

e2e_finish
