#!/usr/bin/env bash
# Mutation testing of one module with mutmut, bounded in time; not part of CI (docs/TESTING.md).
#
#   tools/mutation.sh locomotion/env/rewards.py [MINUTES]      (default 20 minutes)
#
# It works in a scratch copy of the checkout (MUTATION_DIR, by default under $TMPDIR), mutating only
# MODULE and running only the tests that exercise it (TESTS overrides them), one mutant at a time at
# the lowest CPU priority. A run stopped by the time bound keeps its results: run it again to go on
# with the mutants not yet tried. The summary and the surviving mutants' diffs end the output.
# RERUN=1 tries the mutants that survived an earlier run again, against the checkout's tests now.
# FRESH=1 runs every mutant in a fresh pytest process instead of mutmut's forked workers, whose
# verdicts are wrong for the training loops and the signal handler (tools/mutation_fresh.py); with
# FRESH=1, ONLY=TEXT runs only the mutants whose names hold TEXT (ONLY=_learn: one function's).
#
# Environment: MUTMUT (the mutmut executable, e.g. .venv-mut/bin/mutmut), TESTS, MUTATION_DIR,
# RERUN, FRESH, ONLY, WARP_CACHE_PATH (reuse the compiled kernels).
set -euo pipefail

module="${1:?usage: tools/mutation.sh MODULE.py [MINUTES]}"
minutes="${2:-20}"
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
[[ -f "$module" ]] || { echo "mutation.sh: no such module: $module" >&2; exit 2; }
case "$module" in
  locomotion/env/* | locomotion/algos/* | locomotion/terrain/* | locomotion/sim/joint_targets.py | locomotion/train/* \
    | locomotion/distributed.py) ;;
  *) echo "mutation.sh: $module is outside [tool.mutmut] only_mutate in pyproject.toml" >&2; exit 2 ;;
esac
mutmut="${MUTMUT:-mutmut}"
command -v "$mutmut" >/dev/null || { echo "mutation.sh: no $mutmut: pip install -e '.[dev]'" >&2; exit 2; }
mutmut="$(realpath -s "$(command -v "$mutmut")")"  # absolute: the script works in another folder

# The tests that exercise each module, fast ones only (the CLI subprocess tests don't report which
# functions they ran, so mutmut could not select them anyway).
if [[ -z "${TESTS:-}" ]]; then
  case "$module" in
    locomotion/sim/joint_targets.py) TESTS="tests/sim/test_joint_targets.py tests/env/test_observations.py" ;;
    locomotion/env/env.py) TESTS="tests/env tests/sim/test_safety.py" ;;  # the safety filter's wiring
    locomotion/env/*) TESTS="tests/env" ;;
    locomotion/train/off_policy.py) TESTS="tests/train/test_off_policy.py tests/train/test_graph_safety.py" ;;
    locomotion/train/on_policy.py) TESTS="tests/train/test_on_policy.py tests/train/test_graph_safety.py" ;;
    locomotion/distributed.py) TESTS="tests/test_distributed.py tests/algos/test_common.py" ;;
    locomotion/algos/ppo.py) TESTS="tests/algos/test_ppo.py tests/train/test_bootstrap.py tests/train/test_graph_safety.py" ;;
    locomotion/algos/*) TESTS="tests/algos/test_common.py tests/algos/test_sac.py tests/algos/test_td3.py
      tests/algos/test_replay_buffer.py" ;;
    locomotion/terrain/held_out.py) TESTS="tests/terrain
      tests/cli/test_eval_held_out.py::test_specs_malformed_out_of_range_or_beyond_the_heightfield_are_refused
      tests/cli/test_eval_held_out.py::test_a_spec_fixes_its_parameters_and_keeps_the_task_s_other_ranges" ;;
    locomotion/terrain/*) TESTS="tests/terrain tests/env/test_env.py tests/env/test_observations.py" ;;
    locomotion/train/*) TESTS="tests/train" ;;
  esac
fi

name="$(echo "${module%.py}" | tr '/' '.')"
work="${MUTATION_DIR:-${TMPDIR:-/tmp}/locomotion-mutation}/$name"
mkdir -p "$work"
# A fresh copy of the sources and tests; mutmut's results (mutants/) stay for a later run.
for part in locomotion robots tasks tools tests pyproject.toml; do
  rm -rf "${work:?}/$part"
  cp -r "$part" "$work/$part"
done
find "$work" -name __pycache__ -prune -exec rm -rf {} +
# shellcheck disable=SC2086  # TESTS is a list of paths
python3 tools/mutation_prepare.py "$work" "$module" $TESTS

cd "$work"
mkdir -p mutants  # before Python starts: a PYTHONPATH entry missing then is never searched later
echo "mutation.sh: $module, tests: $TESTS, at most $minutes min, in $work"
# The mutated package comes first for the CLI subprocesses that some tests start, too.
export PYTHONPATH="$work/mutants" OMP_NUM_THREADS=1 PYTHONDONTWRITEBYTECODE=1
if [[ -n "${FRESH:-}" ]]; then
  # mutmut's own Python has the project's dependencies: the tests run under it either way
  python="$(dirname "$mutmut")/python"
  # shellcheck disable=SC2086  # TESTS is a list of paths
  "$python" tools/mutation_fresh.py "$minutes" "${RERUN:+1}" $TESTS | tee mutants/last-run.log
  for mutant in $(awk '/^survived: / {print $2}' mutants/last-run.log); do
    echo "=== $mutant"
    "$mutmut" show "$mutant" 2>/dev/null | tail -n +3
  done
  exit 0
fi
survivors() { "$mutmut" results 2>/dev/null | awk -F: '/: (survived|no tests)$/ {print $1}' || true; }
again=()
if [[ -n "${RERUN:-}" ]]; then
  read -r -a again <<<"$(survivors | tr '\n' ' ')"
  echo "mutation.sh: trying the ${#again[@]} survivors again"
  [[ ${#again[@]} -gt 0 ]] || exit 0
  # mutmut maps tests to the functions they run once, and later only adds new tests: map them anew,
  # so that a test extended since counts for the functions it now runs
  rm -f mutants/mutmut-stats.json
fi
run() {
  status=0
  timeout --signal=INT --kill-after=60 "${minutes}m" nice -n 19 "$mutmut" run --max-children 1 "${again[@]}" |
    tee mutants/last-run.log || status=$?
}
run
# A retry of named mutants now and then stops at "Failed to run clean test" though the tests pass;
# a second try goes through.
if grep -aq "Failed to run clean test" mutants/last-run.log; then
  echo "mutation.sh: mutmut's clean run failed; trying once more"
  run
fi
[[ $status -eq 124 ]] && echo "mutation.sh: stopped after $minutes min; run it again to go on"
[[ $status -eq 0 || $status -eq 124 ]] || echo "mutation.sh: mutmut exited with $status"

"$mutmut" export-cicd-stats >/dev/null 2>&1 || true
python3 - <<'EOF'
import json, pathlib
stats = json.loads(pathlib.Path("mutants/mutmut-cicd-stats.json").read_text())
# A mutant no selected test runs ("no_tests") survives as surely as one they run and miss.
caught = stats["killed"] + stats["timeout"] + stats["segfault"]
tried = caught + stats["survived"] + stats["no_tests"] + stats["suspicious"]
print("mutation.sh: " + ", ".join(f"{k} {v}" for k, v in stats.items()))
if tried:
    print(f"mutation.sh: caught {caught} of the {tried} mutants tried ({100 * caught / tried:.1f}%)")
EOF
for mutant in $(survivors); do
  echo "=== $mutant"
  "$mutmut" show "$mutant" 2>/dev/null | tail -n +3
done
