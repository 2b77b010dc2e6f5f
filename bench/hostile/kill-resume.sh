#!/usr/bin/env bash
# Kill -9 at random moments, then resume: each interrupted run must end identical to an
# uninterrupted one (metrics.csv but its wall-time column, result.json but wall_s, the teacher's
# log and the planner's trace). Each trial kills `ilg train` after a random delay, and then
# kills the resume too, at random, up to twice more, before letting it finish.
#
#   bench/hostile/kill-resume.sh [MAZE_TRIALS] [GYM_TRIALS] [path/to/ilg]    (default 16 8)
#
# The Gymnasium trials (Pendulum-v1 through the bridge) need ILG_PYTHON; without it they are
# skipped and the summary says so.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
maze_trials=${1:-16}
gym_trials=${2:-8}
ilg=$(realpath "${3:-$here/target/release/ilg}")
work=$(mktemp -d /tmp/ilg-kill.XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1
cp "$here/examples/two-rooms.toml" "$here/examples/pendulum-upright.toml" .
maze=(train two-rooms.toml --seed 3 --set planner.interval_length=1500 --set planner.budget_steps=30000
      --set learner.hidden=16 --set learner.random_steps=500 --final-episodes 50 --quiet --threads 1)
gym=(train pendulum-upright.toml --set planner.interval_length=600 --set planner.budget_steps=6000
     --set planner.estimation_queries=2 --set learner.hidden=16 --set learner.random_steps=300
     --set planner.illustration_count=3 --final-episodes 4 --quiet --threads 1)

# What must agree: everything but wall times.
digest() {
    cut -d, -f1-15 "$1/metrics.csv"
    python3 -c "import json,sys; r=json.load(open(sys.argv[1])); r.pop('wall_s'); print(json.dumps(r, sort_keys=True))" "$1/result.json"
    cat "$1/teacher.jsonl" "$1/trace.jsonl"
}

# trial NAME MAX_DELAY_S CMD...: an interrupted run of CMD into NAME; prints the kills made.
trial() {
    local name=$1 max=$2
    shift 2
    local kills=0 rounds=0
    "$ilg" "$@" --out "$name" >/dev/null 2>"$name.err" &
    local pid=$!
    while :; do
        sleep "$(python3 -c "import random; print(round(random.uniform(0.05, $max), 2))")"
        if kill -9 "$pid" 2>/dev/null; then kills=$((kills + 1)); fi
        wait "$pid" 2>/dev/null
        rounds=$((rounds + 1))
        [ -e "$name/result.json" ] && [ $rounds -gt 0 ] && break
        # Killed before run.json existed: the run was never made (creation is atomic); train again.
        if [ -e "$name/run.json" ]; then
            "$ilg" resume "$name" --quiet --threads 1 >/dev/null 2>>"$name.err" &
        else
            "$ilg" "$@" --out "$name" >/dev/null 2>>"$name.err" &
        fi
        pid=$!
        if [ $rounds -ge 3 ]; then wait "$pid"; break; fi
    done
    echo "$kills"
}

total=0 same=0 killed=0 unkilled=0
run_trials() {
    local label=$1 n=$2 max=$3
    shift 3
    "$ilg" "$@" --out "ref-$label" >/dev/null 2>"ref-$label.err" || { echo "reference run failed:"; cat "ref-$label.err"; exit 1; }
    local ref
    ref=$(digest "ref-$label")
    for ((i = 0; i < n; i++)); do
        local k
        k=$(trial "$label-$i" "$max" "$@")
        total=$((total + 1))
        killed=$((killed + k))
        [ "$k" -eq 0 ] && unkilled=$((unkilled + 1))
        if [ -e "$label-$i/result.json" ] && [ "$(digest "$label-$i")" = "$ref" ]; then
            same=$((same + 1)); echo "$label trial $i: $k kills, identical"
        else
            echo "$label trial $i: $k kills, DIFFERENT or unfinished"; tail -3 "$label-$i.err"
        fi
        grep -h panicked "$label-$i.err" && echo "  PANIC"
    done
}

t0=$(date +%s.%N)
"$ilg" "${maze[@]}" --out timing >/dev/null 2>&1
maze_s=$(python3 -c "import time; print(max(0.3, time.time() - $t0))")
run_trials two-rooms "$maze_trials" "$maze_s" "${maze[@]}"
if [ -n "${ILG_PYTHON:-}" ] && [ "$gym_trials" -gt 0 ]; then
    t0=$(date +%s.%N)
    "$ilg" "${gym[@]}" --out timing-gym >/dev/null 2>&1
    gym_s=$(python3 -c "import time; print(max(0.3, time.time() - $t0))")
    run_trials pendulum "$gym_trials" "$gym_s" "${gym[@]}"
else
    echo "(Gymnasium trials skipped: ILG_PYTHON is not set)"
fi
echo "summary: $total runs ($((total - unkilled)) killed at least once), $killed kill -9s, $same identical to the uninterrupted run"
[ "$same" -eq "$total" ]
