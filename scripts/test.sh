#!/usr/bin/env bash
# The README's test command after its install step: the test suite, the docs site (mkdocs
# --strict), the examples (the script and the notebook), what an editable install cannot show
# (the wheel, installed with its core dependencies only into a fresh venv outside the checkout,
# running from another directory: shipped robots, experiments by name, the laws under
# nsmc.controllers, the native build from the shipped source, the README's Python snippet), and
# last the type check (mypy). Run from anywhere, with the venv that has nsmc[test] active.
#
# After pytest, the slow stage: the tests marked slow, one at a time: the driver's tests against
# a simulated Franka (franka-sim in a venv of its own under ~/.cache/nsmc, on 127.0.0.1:1337,
# a fixed port) and the native build from an empty cache (two compiles).
#
#   scripts/test.sh                  every stage: pytest slow docs examples wheel types
#   scripts/test.sh STAGE...         those stages only, e.g. `scripts/test.sh docs types`
#   scripts/test.sh --wheel          the wheel smoke test only (same as `scripts/test.sh wheel`)
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python}"

stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(pytest slow docs examples wheel types)
[ "${stages[0]}" = "--wheel" ] && stages=(wheel)
for s in "${stages[@]}"; do
    case "$s" in pytest | slow | docs | examples | types | wheel) ;; *) echo "scripts/test.sh: unknown stage '$s' (pytest, slow, docs, examples, types, wheel)" >&2; exit 2 ;; esac
done
wants() { [[ " ${stages[*]} " == *" $1 "* ]]; }

work="$(mktemp -d "${TMPDIR:-/tmp}/nsmc-test.XXXXXX")"
trap 'rm -rf "$work"' EXIT

# every stage runs, whatever the ones before it gave; the failures are listed at the end
# (each in a subshell with errexit on: not in an `if`, where bash would ignore errexit inside)
failed=()
run_stage() {
    local name="$1" rc
    shift
    set +e
    (
        set -e
        "$@"
    )
    rc=$?
    set -e
    if [ "$rc" -ne 0 ]; then
        failed+=("$name")
        echo "scripts/test.sh: stage '$name' FAILED (exit $rc)" >&2
    fi
}

# two workers (pytest-xdist), a test module to each: the suite is mostly one process waiting
# on another (a command, a browser, a build), so two keep both cores busy; the 25 slowest
# tests are listed at the end (where the suite's time goes, in every CI log)
pytest_stage() { (cd "$repo" && "$python" -m pytest -q -n 2 --dist loadscope --durations=25); }
if wants pytest; then
    echo "== pytest"
    run_stage pytest pytest_stage
fi

slow_stage() {
    # one pytest process per test: each starts its own server on the fixed port, and a server
    # left by a failed test cannot hold the port for the next
    cd "$repo"
    mapfile -t slow_tests < <("$python" -m pytest -m slow --collect-only -q | grep "::")
    [ ${#slow_tests[@]} -gt 0 ] || { echo "scripts/test.sh: no slow tests collected" >&2; return 1; }
    local t bad=0
    for t in "${slow_tests[@]}"; do
        "$python" -m pytest -q -m slow -p no:cacheprovider "$t" || bad=1
    done
    return "$bad"
}
if wants slow; then
    echo "== slow: the driver against franka-sim and the native build from nothing, one test at a time"
    run_stage slow slow_stage
fi

docs_stage() {
    # warnings are errors: a broken link, a missing anchor, a page left out of the nav
    (cd "$repo" && "$python" -m mkdocs build --strict --quiet --site-dir "$work/site")
    [ -s "$work/site/index.html" ] || { echo "scripts/test.sh: mkdocs wrote no index.html" >&2; return 1; }
}
if wants docs; then
    echo "== docs: mkdocs build --strict"
    run_stage docs docs_stage
fi

examples_stage() {
    # from a scratch folder, with a scratch cache: the examples write nothing into the checkout or ~/.cache
    mkdir -p "$work/examples"
    (
        cd "$work/examples"
        export NSMC_CACHE_DIR="$work/examples/cache" MPLBACKEND=Agg
        "$python" "$repo/examples/compare_nsmc_ct.py" script --duration 3
        for f in NSMC/arrays.npz computed_torque/metrics.json cartesian_error.png replay.html; do
            [ -s "script/$f" ] || { echo "scripts/test.sh: examples/compare_nsmc_ct.py wrote no $f" >&2; exit 1; }
        done
        "$python" "$repo/scripts/run_notebook.py" "$repo/examples/quickstart.ipynb" "$work/examples"
        for f in NSMC/arrays.npz computed_torque/metrics.json cartesian_error.png replay.html; do
            [ -s "results/quickstart/$f" ] || { echo "scripts/test.sh: examples/quickstart.ipynb wrote no $f" >&2; exit 1; }
        done
    )
}
if wants examples; then
    echo "== examples"
    run_stage examples examples_stage
fi

# the wheel smoke test: a function run in a subshell, since it changes directory and PATH
wheel_smoke_test() {
step() { echo "== wheel: $*"; }
fail() { echo "scripts/test.sh: wheel smoke test failed: $*" >&2; exit 1; }

step "build"
"$python" -m pip wheel --quiet --no-deps --wheel-dir "$work/dist" "$repo"
wheel=("$work"/dist/nsmc-*.whl)
[ -f "${wheel[0]}" ] || fail "no wheel was built"
# what the wheel must hold: the robot files, the experiments, the laws, the native source
listing="$("$python" -m zipfile -l "${wheel[0]}")"
for needed in nsmc/urdf/planar2.urdf nsmc/experiments/paper_theorem1.toml nsmc/controllers/neuro_sliding_mode.py \
    nsmc/sim/native/plant_step.cpp nsmc/py.typed; do
    grep -q " *$needed " <<<"$listing" || fail "the wheel has no $needed"
done
if grep -qE " (controllers|urdf|experiments)/" <<<"$listing"; then fail "the wheel installs a top-level controllers/, urdf/ or experiments/"; fi

step "install into a fresh venv (core dependencies only)"
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet "${wheel[0]}"
mkdir "$work/elsewhere"
cd "$work/elsewhere"
export PATH="$work/venv/bin:$PATH" NSMC_CACHE_DIR="$work/cache"
# a user's own controllers package in the working directory must not shadow the laws
mkdir controllers && echo 'raise ImportError("the user folder shadowed nsmc.controllers")' >controllers/__init__.py

step "nsmc --version, nsmc build"
nsmc --version
nsmc build | tee build.txt
grep -q "^native plant step: built, " build.txt || fail "nsmc build did not build from the wheel's source"

step "nsmc run (the default experiment, shipped)"
nsmc run --quiet >run.txt || { cat run.txt; fail "nsmc run"; }
tail -n 1 run.txt
for f in metrics.csv metrics.md experiment.toml replay.html; do
    [ -s results/paper_theorem1/$f ] || fail "nsmc run wrote no $f"
done
ls results/paper_theorem1/*/torques.png >/dev/null || fail "nsmc run wrote no figures"

step "nsmc compare of a shipped file, by name"
nsmc compare compare_planar2_payload --quiet --no-html >compare.txt || { cat compare.txt; fail "nsmc compare"; }
tail -n 1 compare.txt
[ "$(wc -l <results/compare_planar2_payload/metrics.csv)" -ge 3 ] || fail "the comparison table has fewer than two runs"

step "nsmc run of a user's file, by path (a copy of a shipped one)"
"$work/venv/bin/python" -c "import nsmc.experiment.experiment as e, shutil; shutil.copy(e.EXPERIMENTS_DIR / 'paper_tbg.toml', 'mine.toml')"
nsmc run mine.toml --quiet --no-plots --no-html --out results/mine >mine.txt || { cat mine.txt; fail "nsmc run mine.toml"; }
[ -s results/mine/metrics.csv ] || fail "nsmc run mine.toml wrote no table"

step "nsmc run --robot ur5: a robot without a file, gains from the model"
nsmc run --robot ur5 --quiet --no-plots --no-html --write-experiment ur5.toml >robot.txt || { cat robot.txt; fail "nsmc run --robot ur5"; }
[ -s results/ur5_default/metrics.csv ] && [ -s ur5.toml ] || fail "nsmc run --robot ur5 wrote no table or no experiment file"
grep -q "^  status *ok" robot.txt || { cat robot.txt; fail "nsmc run --robot ur5: a run was not ok"; }

step "the README's Python snippet"
sed -n '/^## Python API/,/^```$/p' "$repo/README.md" | sed '1,/^```python$/d;/^```$/,$d' >snippet.py
[ -s snippet.py ] || fail "no Python snippet found in README.md"
"$work/venv/bin/python" snippet.py || fail "the README's snippet"
[ -s results/my_run/meta.json ] || fail "the README's snippet saved no run"

step "installed size"
du -sh "$work/venv" | sed 's/^/  venv with the core install: /'
echo "== wheel smoke test passed"
}
if wants wheel; then run_stage wheel wheel_smoke_test; fi

types_stage() { (cd "$repo" && "$python" -m mypy); }
if wants types; then
    echo "== types: mypy (configuration in pyproject.toml)"
    run_stage types types_stage
fi

if [ ${#failed[@]} -gt 0 ]; then
    echo "scripts/test.sh: FAILED stages: ${failed[*]}" >&2
    exit 1
fi
echo "scripts/test.sh: every stage passed (${stages[*]})"
