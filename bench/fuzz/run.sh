#!/usr/bin/env bash
# A time-bounded fuzz of what ilg reads: mutated task files (parse, summary, maze building) and
# mutated run-directory files (run.json, result.json, a checkpoint's state.json and
# safetensors, policy.safetensors) through opening, evaluating and training a run, and mutated
# files of finished BC, Diffusion Policy and HRM runs through their evaluation and drawing.
#
#   bench/fuzz/run.sh [SECONDS_PER_TARGET] [SEED]     (default 60 s each, a new seed each run)
#
# The fuzzer runs under an 8 GiB memory limit, so a huge allocation shows as an abort (a
# finding) instead of swapping the machine. Prints the fuzzer's counts and one summary line;
# exits non-zero on any panic, hang (a case past 20 s) or abort.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
seconds=${1:-60}
seed=${2:-$(date +%s%N)}
out=$(mktemp -d /tmp/ilg-fuzz.XXXXXX)
cd "$here" && cargo build --release --quiet -p ilg --example fuzz || exit 1
(ulimit -v 8388608; exec "$here/target/release/examples/fuzz" --seconds "$seconds" --seed "$seed" --out "$out") \
    >"$out.log" 2>"$out.err"
rc=$?
cat "$out.log"
grep -E 'PANIC|HANG|panicked at|memory allocation' "$out.err" | head -20
case $rc in
    0) verdict="panics 0, hangs 0, aborts 0" ;;
    1) verdict="PANICS (inputs saved in $out)" ;;
    3) verdict="A HANG (input saved in $out)" ;;
    *) verdict="AN ABORT (exit $rc; the last input is in $out)" ;;
esac
echo "summary: fuzz seed $seed, $seconds s per target: $verdict"
[ $rc -eq 0 ] && rm -rf "$out" "$out.log" "$out.err"
exit $rc
