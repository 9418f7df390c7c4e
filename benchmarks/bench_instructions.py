"""Instructions executed by one in-process run - a figure a loaded machine does not disturb.

CPU time on a machine shared with other work moves by 10-30 % between identical runs (cache
and core contention); the instruction count does not (< 0.5 %). Each runtime is run under
valgrind's callgrind with instrumentation off (valgrind's plain speed) through imports, data
loading and one warm run, then on for exactly one ``run_inprocess`` (cores built, loop,
recording finished) - the same work ``bench_sim_speed.py`` times as "CPU" of an in-process
run. A baseline git ref is laid out as the installed package (``bench_sim_speed.build_overlay``).
Needs ``valgrind`` on PATH; a winter day takes ~1-2 min per runtime (the instrumented part
runs ~50x slower than native).

    python benchmarks/bench_instructions.py [--scenario winter-day] [--baseline-ref REF] [--no-baseline]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sim_speed import build_overlay  # noqa: E402

#: the last commit before issue 11's in-process CPU work
DEFAULT_BASELINE_REF = "52b0fdb"

DRIVER = r'''
import os, subprocess, sys, tempfile
from pathlib import Path
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario
sc = load_scenario(sys.argv[1])

def instrument(state):
    # callgrind_control talks to this process through files valgrind polls while it runs code:
    # keep running (not sleeping) until it has answered
    p = subprocess.Popen(["callgrind_control", f"--instr={state}", str(os.getpid())], stdout=subprocess.DEVNULL)
    while p.poll() is None:
        sum(range(1000))
    if p.returncode:
        raise SystemExit(f"callgrind_control --instr={state} failed ({p.returncode})")

with tempfile.TemporaryDirectory() as tmp:
    run_inprocess(sc, Path(tmp) / "warm.mcap", progress=False)
    instrument("on")
    run_inprocess(sc, Path(tmp) / "run.mcap", progress=False)
    instrument("off")
print("N_TICKS", sc.n_ticks)
'''


def count(scenario: str, pythonpath: str | None) -> tuple[int, int]:
    """(instructions of one run, its ticks)."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    with tempfile.TemporaryDirectory() as cwd:
        proc = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=/dev/null",
                               sys.executable, "-c", DRIVER, scenario], env=env, cwd=cwd, capture_output=True,
                              text=True)
    got = re.search(r"Collected : (\d+)", proc.stderr)
    ticks = re.search(r"N_TICKS (\d+)", proc.stdout)
    if proc.returncode != 0 or got is None or ticks is None:
        raise RuntimeError(f"callgrind run failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return int(got.group(1)), int(ticks.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="winter-day")
    ap.add_argument("--baseline-ref", default=DEFAULT_BASELINE_REF, help="git ref to compare with")
    ap.add_argument("--no-baseline", action="store_true")
    args = ap.parse_args()
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        raise SystemExit("valgrind (with callgrind_control) is not installed")
    rows = [("this checkout", None)]
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_baseline:
            rows.append((f"baseline {args.baseline_ref}", str(build_overlay(args.baseline_ref, Path(tmp) / "base"))))
        results = []
        for label, pypath in rows:
            instr, n = count(args.scenario, pypath)
            results.append(instr)
            print(f"{label:<24} {instr / 1e9:7.3f} G instructions per run, {instr / n / 1e3:8.1f} k per tick "
                  f"({n} ticks)", flush=True)
    if len(results) == 2:
        print(f"this / baseline = {results[0] / results[1]:.3f}")


if __name__ == "__main__":
    main()
