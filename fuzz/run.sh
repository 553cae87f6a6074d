#!/usr/bin/env bash
# Runs one fuzz target as BENCHMARKS.md "Fuzzing" records it: one process (the machine
# is shared), 10^7 executions or an hour, whichever comes first, the target's input bound, a
# 10 s timeout and a 2 GiB memory limit per input. New inputs go to fuzz/corpus/<target>/,
# failures to fuzz/artifacts/<target>/, libFuzzer's log to fuzz/logs/<target>.log (one file per
# target, so two targets may run side by side, one per core); the last line printed is the
# target's row of the table in BENCHMARKS.md. Needs a nightly toolchain and cargo-fuzz.
# FUZZ_CORPUS=DIR fuzzes a copy instead (libFuzzer replaces corpus files with smaller ones as it
# goes, which would pull files from under the fuzz_regressions tests running beside it); merge it
# back with `<target> -merge=1 fuzz/corpus/<target> DIR` afterwards.
#
#   fuzz/run.sh <target> [runs] [extra libFuzzer flags…]
set -euo pipefail
cd "$(dirname "$0")"
target=${1:?usage: fuzz/run.sh <target> [runs] [libFuzzer flags…]}
runs=${2:-10000000}
shift $(( $# < 2 ? $# : 2 ))
case $target in
  protocol_decode) max_len=4096 ;;
  protocol_key) max_len=128 ;;
  tello_state) max_len=1100 ;;   # just over MAX_STATE_LEN (1024): the oversized path too
  tello_reply) max_len=300 ;;    # just over MAX_REPLY_LEN (256)
  tello_command) max_len=1024 ;;
  annexb) max_len=4096 ;;
  replay_line) max_len=4096 ;;
  config) max_len=16384 ;;       # the shipped experiment files are up to ~12 kB
  *) echo "unknown target $target" >&2; exit 2 ;;
esac
mkdir -p logs
log="logs/$target.log"
start=$(date +%s.%N)
status=0
# One fuzzing process in the foreground: its log is its standard error.
corpus=()
if [ -n "${FUZZ_CORPUS:-}" ]; then
  [ -d "$FUZZ_CORPUS" ] || cp -r "corpus/$target" "$FUZZ_CORPUS"
  corpus=("$FUZZ_CORPUS")
fi
cargo +nightly fuzz run --target-dir "${CARGO_TARGET_DIR:-/work/target-fuzz}" "$target" "${corpus[@]}" -- \
  -runs="$runs" -max_total_time=3600 -max_len="$max_len" -timeout=10 -rss_limit_mb=2048 \
  -print_final_stats=1 "$@" >"$log" 2>&1 || status=$?
end=$(date +%s.%N)
tail -n 30 "$log"
execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
final=$(grep -E '^#[0-9]+' "$log" | tail -n 1 | grep -oE 'cov: [0-9]+ ft: [0-9]+' || true)
python3 -c 'import sys; t, n, a, b, c = sys.argv[1:]; w = float(b) - float(a)
print(f"| {t} | {int(n or 0):,} | {int(n or 0) / w:,.0f} | {w:,.0f} s | {c} |")' \
  "$target" "$execs" "$start" "$end" "$final"
exit "$status"
