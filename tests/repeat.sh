#!/usr/bin/env bash
# Run the tests N times in a row and count the green runs (not in CI).  Usage, from the
# repository root:
#
#   tests/repeat.sh 20                      # the whole suite 20 times
#   tests/repeat.sh 20 tests/test_faults.py::test_ctrl_c_keeps_results_and_exits_130
#
# Each run is shuffled by pytest-randomly with its own seed (printed in the log as
# "seed N" at the end; replay one with `python -m pytest --randomly-seed=N`).
# Logs go to ${REPEAT_LOGS:-/tmp/pendulum3d-repeat}/run-<k>.log.
set -uo pipefail
runs=${1:?usage: tests/repeat.sh N [pytest arguments]}
shift
logs=${REPEAT_LOGS:-/tmp/pendulum3d-repeat}
mkdir -p "$logs"
green=0
for k in $(seq 1 "$runs"); do
    python -m pytest -p no:cacheprovider "$@" > "$logs/run-$k.log" 2>&1
    code=$?
    seed=$(grep -o 'seed [0-9]*' "$logs/run-$k.log" | head -1)
    summary=$(tail -1 "$logs/run-$k.log")
    echo "run $k/$runs: exit $code ($seed) $summary"
    [ "$code" -eq 0 ] && green=$((green + 1))
done
echo "$green of $runs runs green"
[ "$green" -eq "$runs" ]
