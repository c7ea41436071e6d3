# Shared by the tests/e2e scripts (sourced, after `set -uo pipefail`):
# the sample-data check, a work folder removed at exit (with the server
# started into $server_pid killed), and the check/refused reporters whose
# counts `e2e_finish` prints and turns into the exit status.
data=${TRANSEG_SAMPLE_DATA:-../shared/data}
if [[ ! -d $data/davis2016/JPEGImages/480p/blackswan ]]; then
  echo "SKIP: sample data not found at $data (set TRANSEG_SAMPLE_DATA)"
  exit 77
fi
work=$(mktemp -d)
server_pid=""
e2e_cleanup() {
  [[ -n $server_pid ]] && kill -9 "$server_pid" 2>/dev/null
  rm -rf "$work"
}
trap e2e_cleanup EXIT
passes=0
failures=0
check() {  # check DESCRIPTION COMMAND...: the command must succeed
  if "${@:2}"; then
    echo "ok   - $1"; passes=$((passes + 1))
  else
    echo "FAIL - $1"; failures=$((failures + 1))
  fi
}
refused() {  # refused DESCRIPTION CODE PATTERN COMMAND...: exit 1, one line "CODE: ...PATTERN..."
  local description=$1 code=$2 pattern=$3
  "${@:4}" >/dev/null 2>"$work/err"
  local rc=$?
  if [[ $rc -eq 1 && $(wc -l <"$work/err") -eq 1 ]] && grep -q "$code: .*$pattern" "$work/err"; then
    echo "ok   - $description"; passes=$((passes + 1))
  else
    echo "FAIL - $description (exit $rc: $(cat "$work/err"))"; failures=$((failures + 1))
  fi
}
e2e_finish() {
  echo "$passes passed, $failures failed"
  [[ $failures -eq 0 ]]
}
