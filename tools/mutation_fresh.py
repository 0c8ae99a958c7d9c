"""Run mutmut's mutants of one module, each in a fresh pytest process (tools/mutation.sh, FRESH=1).

    python3 tools/mutation_fresh.py MINUTES AGAIN TEST...     (in the scratch copy)

mutmut runs every mutant in a process forked from one that has imported the tests. For the training
loops and the signal handler that gives wrong verdicts both ways (docs/TESTING.md): a forked child
may not be the main thread, and torch and Warp are not fork-safe once used. Here mutmut only makes
the mutants, and each gets its own `python -m pytest -x` with `MUTANT_UNDER_TEST` set, which
mutmut's trampolines read, so the CLI and torchrun subprocesses that a test starts run it too.
Verdicts go to `mutants/fresh-results.json` by name, with the hash of the function mutated: a run
stopped by the time bound goes on where it stopped, a function edited since is run again,
AGAIN=1 tries the survivors again, and ONLY=TEXT runs only the mutants whose names hold TEXT (the
rest keep their verdicts). pytest's exit 0 is a survivor; a failure (1), an interrupted run (2, as
from a stray KeyboardInterrupt), a death by signal and a timeout are caught; 3, 4 and 5 say the
tests could not run at all, which stops the run rather than count as caught.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path("mutants/fresh-results.json")
SURVIVED, CAUGHT, TIMEOUT = "survived", "caught", "timeout"
NOT_RUN = {3: "internal error", 4: "usage error", 5: "no tests collected"}


def generate_mutants() -> dict[str, str]:
    """mutmut's first step without its run (functions of mutmut 3.8.1, the dev extra's pin): each
    mutant's name, with the hash of the function it mutates, so that a verdict on a function edited
    since is not reused."""
    from mutmut.__main__ import create_mutants
    from mutmut.mutation.trampoline import set_mutant_under_test
    from mutmut.utils.file_utils import copy_also_copy_files, copy_src_dir, setup_source_paths

    set_mutant_under_test("mutant_generation")
    with contextlib.redirect_stdout(io.StringIO()):  # it names every file it copies
        copy_src_dir()
        copy_also_copy_files()
        setup_source_paths()
        create_mutants(1)
    hashes: dict[str, str] = {}
    for meta in sorted(Path("mutants").rglob("*.py.meta")):
        record = json.loads(meta.read_text())
        for name in record["exit_code_by_key"]:
            function = name.rsplit(".", 1)[1].rsplit("__mutmut_", 1)[0]
            hashes[name] = record["hash_by_function_name"][function]
    return hashes


def run_tests(tests: list[str], mutant: str, timeout: float) -> tuple[int | None, str]:
    """pytest's exit code with `mutant` active ("" for none), None if it ran past `timeout`, and
    the end of its output. Whatever it started is killed after it (a CLI that a mutant keeps from
    stopping would slow every later mutant into a false timeout)."""
    env = {**os.environ, "MUTANT_UNDER_TEST": mutant, "PYTHONPATH": str(Path("mutants").resolve())}
    command = ["nice", "-n", "19", sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider"]
    with subprocess.Popen(
        [*command, *tests],
        cwd="mutants",
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # its own process group, with the CLI and torchrun processes it starts
    ) as pytest:
        try:
            output, _ = pytest.communicate(timeout=timeout)
            code: int | None = pytest.returncode
        except subprocess.TimeoutExpired:
            output, code = b"", None
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pytest.pid, signal.SIGKILL)
    return code, output.decode(errors="replace")[-3000:]


def main(minutes: float, again: bool, tests: list[str]) -> None:
    deadline = time.monotonic() + 60 * minutes
    hashes = generate_mutants()
    stored: dict[str, list[str]] = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results = {name: verdict for name, (verdict, digest) in stored.items() if hashes.get(name) == digest}
    todo = [n for n in hashes if n not in results or (again and results[n] == SURVIVED)]
    todo = [n for n in todo if os.environ.get("ONLY", "") in n]  # ONLY=_learn: that function's mutants
    print(
        f"mutation_fresh.py: {len(todo)} of {len(hashes)} mutants to run, each in a fresh pytest", flush=True
    )

    start = time.monotonic()
    clean, output = run_tests(tests, "", timeout=60 * minutes)
    if clean != 0:
        print(output)
        sys.exit(f"mutation_fresh.py: the tests fail with no mutant (pytest exit {clean}): fix them first")
    limit = 3 * (time.monotonic() - start) + 30  # a mutant that loops forever is caught by this

    for name in todo:
        if time.monotonic() + limit > deadline:
            print(f"mutation_fresh.py: stopped at the time bound; {len(todo) - todo.index(name)} left")
            break
        code, _ = run_tests(tests, name, limit)
        if code in NOT_RUN:
            sys.exit(f"mutation_fresh.py: pytest's {NOT_RUN[code]} for {name}: the tests did not run")
        results[name] = SURVIVED if code == 0 else TIMEOUT if code is None else CAUGHT
        print(f"mutation_fresh.py: {results[name]} {name}", flush=True)
        stored = {n: [verdict, hashes[n]] for n, verdict in results.items()}
        partial = RESULTS.with_suffix(".tmp")  # replaced whole: a stop mid-write keeps the last file
        partial.write_text(json.dumps(stored, indent=1, ensure_ascii=False) + "\n")
        os.replace(partial, RESULTS)

    tried = len(results)
    caught = sum(verdict != SURVIVED for verdict in results.values())
    if tried:
        share = 100 * caught / tried
        print(f"mutation_fresh.py: caught {caught} of the {tried} mutants tried ({share:.1f}%)")
    for name, verdict in results.items():
        if verdict == SURVIVED:
            print(f"survived: {name}")


if __name__ == "__main__":
    main(float(sys.argv[1]), sys.argv[2] == "1", sys.argv[3:])
