#!/usr/bin/env bash
# Re-runs every failure issue 14 listed (hostile input and damaged runs) against an `ilg`
# binary and prints, for each, the command, the exit status and the first lines of the message.
# A case FAILS if `ilg` panics, aborts, is killed by a signal, runs past its time limit, or
# (for the damage cases) changes a file it should have left alone.
#
#   bench/hostile/recheck.sh [path/to/ilg]        (default: target/release/ilg)
#
# Gymnasium cases need ILG_PYTHON (a Python with gymnasium); without it they are skipped and
# say so. Memory is capped at 8 GiB per command (ulimit -v) so a huge allocation shows as an
# abort instead of swapping the machine.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
ilg=$(realpath "${1:-$here/target/release/ilg}")
work=$(mktemp -d /tmp/ilg-recheck.XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1
fails=0
cases=0

# run LIMIT_S DESCRIPTION -- ARGS...: runs `ilg ARGS` under a time and memory limit.
run() {
    local limit=$1 what=$2
    shift 3
    cases=$((cases + 1))
    local out rc t0 ms
    t0=$(date +%s%N)
    out=$( (ulimit -v 8388608; timeout -s KILL "$limit" "$ilg" "$@") 2>&1)
    rc=$?
    ms=$((($(date +%s%N) - t0) / 1000000))
    local verdict=ok
    if grep -q 'panicked' <<<"$out"; then verdict=PANIC
    elif [ $rc -eq 137 ]; then verdict=HANG
    elif [ $rc -gt 128 ]; then verdict="ABORT (signal $((rc - 128)))"
    fi
    [ "$verdict" = ok ] || fails=$((fails + 1))
    printf '### %s\n$ ilg %s\nexit %s, %s, %s ms\n' "$what" "$*" "$rc" "$verdict" "$ms"
    head -c 600 <<<"$out" | sed 's/^/    /'
    echo
}

maze() { # maze NAME LAYOUT: a one-edge maze task with the given layout table
    cat >"$1" <<T
name = "Hostile"
[env.point-maze]
layout = $2
start = { room = [0, 0] }
[ilg]
source = "A"
[[ilg.vertex]]
name = "A"
landmark = { room = [0, 0] }
[[ilg.vertex]]
name = "B"
landmark = { room = [0, 1] }
[[ilg.edge]]
from = "A"
to = "B"
T
}
small=(--set planner.interval_length=1000 --set planner.budget_steps=2000
       --set learner.hidden=8 --set learner.random_steps=200 --final-episodes 4 --quiet)
# Settings with which the two-room task reaches its final landmark in seconds (for the damage).
learns=(--set planner.interval_length=5000 --set planner.budget_steps=150000 --final-episodes 20 --quiet)
cp "$here/examples/two-rooms.toml" two-rooms.toml

echo "## 1. sizes"
maze grid.toml '{ room-grid = 1000000000 }'
run 20 "room-grid of 10^9" -- check grid.toml
maze gridmax.toml '{ room-grid = 18446744073709551615 }'
run 20 "room-grid of u64::MAX" -- check gridmax.toml
maze diag.toml '{ diagonal = 100000 }'
run 20 "diagonal = 100000" -- check diag.toml
run 20 "train on diagonal = 100000" -- train diag.toml --out diag-run --quiet
for kv in learner.hidden=9223372036854775807 planner.illustration_count=9223372036854775807 \
          learner.hidden=100000 learner.batch_size=1000000; do
    run 60 "--set $kv" -- train two-rooms.toml --set "$kv" --quiet --out "run-$kv"
    if [ -e "run-$kv" ]; then
        run 20 "resume after --set $kv" -- resume "run-$kv" --quiet
        run 20 "train --out the same directory after --set $kv" -- train two-rooms.toml "${small[@]}" --out "run-$kv"
    else
        echo "    (no directory left behind)"
    fi
done
run 20 "--seeds 0-u64::MAX" -- train two-rooms.toml --seeds 0-18446744073709551615 --quiet --out seeds

echo "## 2. hangs"
maze diagmax.toml '{ diagonal = 18446744073709551615 }'
run 20 "check on diagonal = u64::MAX" -- check diagmax.toml
for n in 3000 10000 20000; do
    {
        echo 'name = "Chain"'
        echo '[env.point-maze]'
        echo 'layout = { diagonal = 3 }'
        echo 'start = { room = [1, 1] }'
        echo '[ilg]'
        echo 'source = "v0"'
        for ((i = 0; i < n; i++)); do printf '[[ilg.vertex]]\nname = "v%d"\nlandmark = { room = [1, 1] }\n' $i; done
        for ((i = 1; i < n; i++)); do printf '[[ilg.edge]]\nfrom = "v%d"\nto = "v%d"\n' $((i - 1)) $i; done
    } >chain$n.toml
    run 10 "check on a $n-vertex chain" -- check chain$n.toml
done
mkfifo fifo.toml
run 10 "check on a FIFO" -- check fifo.toml

echo "## 3. accepted by check, rejected by train without a place"
sed 's/interval_length = 5_000/interval_length = 18446744073709551615/' two-rooms.toml >huge-interval.toml
run 20 "check with interval_length = u64::MAX" -- check huge-interval.toml
run 20 "train with interval_length = u64::MAX" -- train huge-interval.toml --quiet --out huge-interval
run 20 "--set above i64::MAX" -- train two-rooms.toml --set planner.budget_steps=18446744073709551615 --quiet --out above-i64

echo "## 4. silent wrong answers"
run 600 "a finished run that reached its final landmark (the source of the damage below)" -- train two-rooms.toml "${learns[@]}" --out base
[ -e base/policy.safetensors ] || { echo "    FAIL: the base run reached no final landmark"; fails=$((fails + 1)); }
damaged() { rm -rf "$1"; cp -r base "$1"; }
damaged nockpt; rm -rf nockpt/checkpoints
run 60 "eval with checkpoints/ deleted" -- eval nockpt --episodes 4
run 60 "resume with checkpoints/ deleted" -- resume nockpt --quiet
run 60 "graph with checkpoints/ deleted" -- graph nockpt -o nockpt.svg
damaged flipped
w=$(ls -d flipped/checkpoints/*/ | tail -1)learner.safetensors
python3 - "$w" <<'P'
import sys
p = sys.argv[1]; b = bytearray(open(p, 'rb').read()); b[-9] ^= 0x10; open(p, 'wb').write(b)
P
run 60 "resume with a flipped bit in the learner's weights" -- resume flipped --quiet
damaged policy
python3 - policy/policy.safetensors <<'P'
import sys
p = sys.argv[1]; b = bytearray(open(p, 'rb').read()); b[-9] ^= 0x10; open(p, 'wb').write(b)
P
run 60 "eval with a flipped bit in policy.safetensors" -- eval policy --episodes 4
for edit in 's/"gamma": [0-9.e-]*/"gamma": 7.0/' 's/"episode_length": [0-9]*/"episode_length": 0/'; do
    damaged edited
    sed -i "$edit" edited/run.json
    run 60 "resume after editing run.json ($edit)" -- resume edited --quiet
    run 60 "eval after editing run.json ($edit)" -- eval edited --episodes 4
done
run 20 "eval --episodes 0" -- eval base --episodes 0
damaged shape
w=$(ls -d shape/checkpoints/*/ | tail -1)learner.safetensors
python3 - "$w" <<'P'
import sys, json, struct
p = sys.argv[1]; b = open(p, 'rb').read(); n = struct.unpack('<Q', b[:8])[0]
h = json.loads(b[8:8 + n]); k = next(k for k in h if k != '__metadata__')
h[k]['shape'] = [h[k]['shape'][0] + 7] + h[k]['shape'][1:]
s = json.dumps(h).encode(); s += b' ' * (n - len(s)) if len(s) <= n else b''
open(p, 'wb').write(struct.pack('<Q', len(s)) + s + b[8 + n:])
P
run 60 "resume with a wrong shape in a checkpoint header" -- resume shape --quiet
before=$(md5sum base/metrics.csv)
run 60 "plot -o RUN/metrics.csv" -- plot base -o base/metrics.csv
if [ "$(md5sum base/metrics.csv)" = "$before" ]; then echo "    (metrics.csv unchanged)"; else echo "    FAIL: metrics.csv was overwritten"; fails=$((fails + 1)); fi

echo "## 7. small"
damaged stray; mkdir stray/checkpoints/ckpt-999999
run 60 "resume with a stray empty ckpt-999999" -- resume stray --quiet
run 60 "eval with a stray empty ckpt-999999" -- eval stray --episodes 4
mkdir -p halfmade/checkpoints
run 20 "resume of a directory with only checkpoints/" -- resume halfmade --quiet
run 60 "train --out a directory with only checkpoints/" -- train two-rooms.toml "${small[@]}" --out halfmade
mkdir -p .made.making-999999 && : >.made.making-999999/.lock
run 60 "train --out a directory next to a creation killed half-way (.made.making-PID)" -- train two-rooms.toml "${small[@]}" --out made
[ -e .made.making-999999 ] && { echo "    FAIL: the abandoned half-made directory is still there"; fails=$((fails + 1)); } || echo "    (the abandoned half-made directory was cleared)"
run 60 "an HRM run (the source of the edits below)" -- baseline hrm two-rooms.toml --set hrm.budget_steps=600 --set hrm.random_steps=100 --set hrm.hidden=16 --final-episodes 2 --eval-episodes 1 --quiet --out hrm
for edit in 's/"hidden": 16/"hidden": 9223372036854775807/' 's/"gamma": 0.99/"gamma": 7.0/'; do
    rm -rf hrm-edited; cp -r hrm hrm-edited
    sed -i -e "$edit" -e 's/"budget_steps": 600/"budget_steps": 1200/' hrm-edited/run.json
    run 60 "resume an HRM run after editing run.json ($edit)" -- resume hrm-edited --quiet
done
rm -rf hrm-flipped; cp -r hrm hrm-flipped
sed -i 's/"budget_steps": 600/"budget_steps": 1200/' hrm-flipped/run.json
python3 - hrm-flipped/checkpoint.safetensors <<'P'
import sys
p = sys.argv[1]; b = bytearray(open(p, 'rb').read()); b[-9] ^= 0x10; open(p, 'wb').write(b)
P
run 60 "resume an HRM run with a flipped bit in its checkpoint" -- resume hrm-flipped --quiet
run 20 "a missing file (error: error:?)" -- check missing.toml
run 20 "--set with spaces around the dots" -- train two-rooms.toml "${small[@]}" --set " planner . budget_steps = 1000" --out spaces
[ -e spaces/run.json ] && grep -o '"budget_steps": [0-9]*' spaces/run.json | sed 's/^/    run.json: /'

echo "## 5, 6. concurrency and the bridge"
if [ -n "${ILG_PYTHON:-}" ]; then
    cp "$here/examples/pendulum-upright.toml" pend.toml
    pend=(--set planner.interval_length=1000 --set planner.budget_steps=2000 --set learner.hidden=8
          --set learner.random_steps=200 --set planner.illustration_count=2 --final-episodes 2 --quiet)
    ( "$ilg" train pend.toml "${pend[@]}" --out same >a.log 2>&1; echo $? >a.rc ) &
    ( "$ilg" train pend.toml "${pend[@]}" --seed 1 --out same >b.log 2>&1; echo $? >b.rc ) &
    wait
    cases=$((cases + 1))
    echo "### two trains of a Gymnasium task into one directory"
    echo "exit $(cat a.rc) and $(cat b.rc)"; sed 's/^/    /' a.log b.log | head -8
    if [ "$(cat a.rc)$(cat b.rc)" != 02 ] && [ "$(cat a.rc)$(cat b.rc)" != 20 ]; then
        echo "    FAIL: expected one success and one 'in use' error"; fails=$((fails + 1))
    fi
    export ILG_BRIDGE_TIMEOUT=5
    "$ilg" train pend.toml "${pend[@]}" --set planner.budget_steps=200000 --out stopped >s.log 2>&1 &
    pid=$!
    sleep 4
    pkill -STOP -P "$pid"
    sleep 12
    cases=$((cases + 1))
    echo "### a stopped Python child (kill -STOP), ILG_BRIDGE_TIMEOUT=5"
    if kill -0 "$pid" 2>/dev/null; then
        echo "    FAIL: still running after 12 s"; fails=$((fails + 1)); kill -KILL "$pid"
    else
        wait "$pid"; echo "exit $?"; sed 's/^/    /' s.log | head -4
    fi
    pkill -CONT -P "$pid"
    unset ILG_BRIDGE_TIMEOUT
    "$ilg" train pend.toml "${pend[@]}" --set planner.budget_steps=200000 --out killed >k.log 2>&1 &
    pid=$!
    sleep 4
    pkill -KILL -P "$pid"
    wait "$pid"
    echo "k=$?" >k.rc
    cases=$((cases + 1))
    echo "### a killed Python child (kill -9)"
    cat k.rc; sed 's/^/    /' k.log | head -4
    grep -q panicked k.log && { echo "    FAIL: panic"; fails=$((fails + 1)); }
else
    echo "(skipped: ILG_PYTHON is not set)"
fi

echo
echo "summary: $cases cases, $fails failed (panics, aborts, hangs or files changed)"
[ $fails -eq 0 ]
