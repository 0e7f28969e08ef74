#!/usr/bin/env bash
# Mutation testing with mutmut (not in CI: slow).  Usage, from the repository root:
#
#   tests/mutation.sh                                   # [tool.mutmut] only_mutate of pyproject
#   tests/mutation.sh 'src/pendulum3d/cosim/master.py'  # only these (globs, staged paths)
#   MUTATION_TESTS='tests/test_sweep.py -k "not cluster"' tests/mutation.sh 'src/pendulum3d/cosim/sweep.py'
#                                       # these pytest arguments in place of the selection
#   MUTATION_MUTANTS='pendulum3d.cosim.master.x_algebraic_loops*' tests/mutation.sh ...
#                                       # only the mutants of these names (mutmut's globs)
#   MUTATION_ISOLATION=forkserver tests/mutation.sh ... # mutmut's process_isolation: each
#                                       # mutant forked from a server that only collected the
#                                       # tests, not from mutmut's process that ran them: a
#                                       # thread they left there (Dask's offload thread, which
#                                       # every scheduler in the process uses) is missing in a
#                                       # forked child, and a Dask cluster there hangs
#   tests/mutation.sh --plan [NAME ...]     # the runs of tests/mutation-plan.txt (each module
#                                       # on the tests written for it), or those named
#
# mutmut names a mutant by its file's path below ./ or src/, and the tests import the
# package as pendulum3d.<folder>: so the package is staged as src/pendulum3d/<folder> in
# a scratch folder ($MUTATION_DIR, default /tmp/pendulum3d-mutation), with tests/, studies/,
# scenarios/ and pyproject.toml beside it, and mutmut runs there on the tests of
# [tool.mutmut] pytest_add_cli_args_test_selection (the fast model and master tests).
# The scores per module: `tests/mutation.sh` prints mutmut's results at the end; the
# last run's numbers and the survivors accepted are in docs/testing.md.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
stage=${MUTATION_DIR:-/tmp/pendulum3d-mutation}
if [ "${1:-}" = "--plan" ]; then  # tests/mutation-plan.txt: one run per line, $stage-<name>
    shift
    set -f  # the modules and mutant names are globs for the staged tree and for mutmut
    stages=()
    while IFS='|' read -r name modules selection mutants isolation; do
        name=${name//[[:space:]]/}
        case "$name" in ''|'#'*) continue ;; esac
        if [ "$#" -gt 0 ] && ! printf '%s\n' "$@" | grep -qx "$name"; then continue; fi
        echo "$name: $stage-$name.log" >&2
        # shellcheck disable=SC2086  # the modules are split on spaces
        MUTATION_DIR="$stage-$name" MUTATION_TESTS="$selection" MUTATION_MUTANTS="$mutants" \
            MUTATION_ISOLATION="${isolation//[[:space:]]/}" \
            bash "$0" $modules > "$stage-$name.log" 2>&1 < /dev/null
        stages+=("$stage-$name")
    done < "$root/tests/mutation-plan.txt"
    python "$root/tests/mutation_score.py" "${stages[@]}"
    exit 0
fi
rm -rf "$stage"
mkdir -p "$stage/src/pendulum3d"
for folder in plant camera controllers fmus cosim scenarios; do
    cp -r "$root/$folder" "$stage/src/pendulum3d/$folder"
done
cp "$root"/api/*.py "$stage/src/pendulum3d/"  # the package pendulum3d itself (pyproject.toml)
cp -r "$root/tests" "$root/scenarios" "$root/studies" "$root/pyproject.toml" "$stage/"
find "$stage" -name __pycache__ -prune -exec rm -rf {} +
# the staged configuration: the modules given (globs of staged paths) in place of the
# configured ones; test files of the selection that this checkout lacks left out
python - "$stage" "$@" <<'PY'
import json, os, re, shlex, sys
from pathlib import Path

stage, patterns = Path(sys.argv[1]), sys.argv[2:]
path = stage / "pyproject.toml"
text = path.read_text()
if patterns:
    text = re.sub(r"(?ms)^only_mutate = \[.*?\]", f"only_mutate = {json.dumps(patterns)}", text)
if os.environ.get("MUTATION_TESTS"):
    selection = json.dumps(shlex.split(os.environ["MUTATION_TESTS"]))
    text = re.sub(
        r"(?ms)^pytest_add_cli_args_test_selection = \[.*?\n\]",
        lambda _: f"pytest_add_cli_args_test_selection = {selection}",
        text,
    )
if os.environ.get("MUTATION_ISOLATION"):
    text = text.replace(
        "[tool.mutmut]\n", f'[tool.mutmut]\nprocess_isolation = "{os.environ["MUTATION_ISOLATION"]}"\n'
    )
for name in re.findall(r'"(tests/test_\w+\.py)",\n', text):
    if not (stage / name).exists():
        text = text.replace(f'    "{name}",\n', "")
path.write_text(text)
PY
cd "$stage"
# the original package must not be importable: mutmut puts mutants/src first on sys.path
unset PYTHONPATH
export COSIM_FMU_DIR="$stage/fmus-built"
# shellcheck disable=SC2086  # the names are globs, split on spaces
mutmut run --max-children "${MUTATION_JOBS:-2}" ${MUTATION_MUTANTS:-} || true
mutmut results --all true > results.txt || true
python "$root/tests/mutation_score.py" "$stage"
echo "survivors: cd $stage && mutmut results; mutmut show NAME"
