#!/usr/bin/env bash
# End-to-end test of `transeg live`: a reference sequence (DAVIS blackswan
# frames 0-7, mask of frame 0) uploaded and annotated through the CLI, then
# frames 1-7 streamed live embedded and to a separate transeg-server over a
# unix socket: both write the same id PNGs byte for byte; a bad reference is
# one NOT_FOUND line and exit 1, and the server keeps serving.
# Usage: live_e2e_test.sh TRANSEG TRANSEG_SERVER (run from the repo root).
set -uo pipefail
transeg=$1
server=$2
source "$(dirname "$0")/e2e_lib.sh"
davis=$data/davis2016

mkdir -p "$work/reference" "$work/live" "$work/masks"
for i in 0 1 2 3 4 5 6 7; do
  cp "$davis/JPEGImages/480p/blackswan/0000$i.jpg" "$work/reference/"
done
for i in 1 2 3 4 5 6 7; do
  cp "$davis/JPEGImages/480p/blackswan/0000$i.jpg" "$work/live/"
done
cp "$davis/Annotations/480p/blackswan/00000.png" "$work/masks/"

"$transeg" upload "$work/reference" --sequence swan --data-dir "$work/store" --no-progress >/dev/null
check "reference uploaded" test $? -eq 0
"$transeg" push-masks "$work/masks" --sequence swan --ontology davis --data-dir "$work/store" \
  --no-progress >/dev/null
check "reference annotated" test $? -eq 0

out=$("$transeg" live "$work/live" --reference swan --sequence robot --out "$work/embedded" \
  --data-dir "$work/store" --no-progress)
check "embedded live exits 0" test $? -eq 0
check "embedded live summary counts 7 frames at a rate" \
  grep -Eq "^live robot from reference swan \(model builtin\): 7 frames in .* frames/s" <<<"$out"
check "embedded live writes 7 id PNGs" test "$(ls "$work/embedded" | wc -l)" -eq 7
check "results are named by index" test -f "$work/embedded/000006.png"

sock="unix:$work/server.sock"
"$server" --listen "$sock" --metrics_listen "" --data_dir "$work/store" 2>"$work/server.log" &
server_pid=$!
for _ in $(seq 100); do "$transeg" sequences --server "$sock" >/dev/null 2>&1 && break; sleep 0.1; done
"$transeg" live "$work/live" --reference swan --sequence robot --out "$work/remote" \
  --server "$sock" --no-progress >/dev/null
check "remote live exits 0" test $? -eq 0
check "remote and embedded results are byte-identical" diff -r "$work/embedded" "$work/remote"

"$transeg" live "$work/live" --reference nosuch --server "$sock" --no-progress >/dev/null 2>"$work/err"
check "unknown reference exits 1" test $? -eq 1
check "unknown reference is one NOT_FOUND line naming it" \
  bash -c "[[ \$(wc -l <'$work/err') -eq 1 ]] && grep -q 'NOT_FOUND: .*nosuch' '$work/err'"
"$transeg" live "$work/live" --reference swan --server "$sock" --max-frames 2 --no-progress \
  >"$work/again.txt"
check "the server still serves (2 frames)" grep -q ": 2 frames in" "$work/again.txt"
kill -TERM "$server_pid"; wait "$server_pid"; server_pid=""

e2e_finish
