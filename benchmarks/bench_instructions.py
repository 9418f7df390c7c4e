"""Instructions executed by one in-process run - a figure a loaded machine does not disturb.

CPU time on a machine shared with other work moves by 10-30 % between identical runs (cache
and core contention); the instruction count does not (< 0.5 %). Each runtime is run under
valgrind's callgrind with instrumentation off (valgrind's plain speed) through imports, data
loading and one warm run, then on for exactly one ``run_inprocess`` (cores built, loop,
recording finished), counted only inside one ``functools.reduce`` call around it (callgrind's
``--toggle-collect``: the polling that switches instrumentation on and off is not counted, so
repeated counts agree to ~0.1 %); a second process counts building the cores alone, and the loop is the
difference - what ``bench_sim_speed.py`` reports as "loop CPU". A baseline git ref is laid out as the installed package (``bench_sim_speed.build_overlay``).
Needs ``valgrind`` on PATH; a winter day takes a few minutes per runtime (the instrumented part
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
import functools, importlib, os, subprocess, sys, tempfile
from pathlib import Path
import thermalsim.runtime.plan as plan_mod
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario
scenario, part = sys.argv[1], sys.argv[2]
sc = load_scenario(scenario)
try:                                   # runtimes before the pool memo have none
    memo = getattr(importlib.import_module("thermalsim.occupancy.setup"), "PROCESS_POOL_MEMO", None)
except ImportError:
    memo = None

def instrument(state):
    # callgrind_control talks to this process through files valgrind polls while it runs code:
    # keep running (not sleeping) until it has answered
    p = subprocess.Popen(["callgrind_control", f"--instr={state}", str(os.getpid())], stdout=subprocess.DEVNULL)
    while p.poll() is None:
        sum(range(1000))
    if p.returncode:
        raise SystemExit(f"callgrind_control --instr={state} failed ({p.returncode})")

with tempfile.TemporaryDirectory() as tmp:
    run_inprocess(sc, Path(tmp) / "warm.mcap", progress=False)      # data caches warm, as a first run leaves them
    if memo is not None:
        memo.clear()                   # a single run builds its own occupancy pool (bench_sim_speed.py)
    def measured():
        if part == "run":
            run_inprocess(sc, Path(tmp) / "run.mcap", progress=False)
            return []
        p = plan_mod.build_plan(sc)     # building the cores only: the run's start-up
        return [p.make_core(n, sc, sc.run_id, Path(tmp) / "cores.mcap" if p.spec(n).records_all else None)
                for n in p.names]

    instrument("on")
    # counted: only what runs inside this one C call (valgrind --toggle-collect), not the
    # polling around callgrind_control, whose length follows the machine's load
    cores = functools.reduce(lambda _a, _b: measured(), [0, 1])
    instrument("off")
    if part != "run":
        for core in cores:
            rec = getattr(core, "recorder", None)
            if rec is not None:
                rec.finish("aborted")
print("N_TICKS", sc.n_ticks)
'''


def count(scenario: str, part: str, pythonpath: str | None) -> tuple[int, int]:
    """(instructions of one run - ``part`` "run" - or of building its cores - "build", its ticks)."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    with tempfile.TemporaryDirectory() as cwd:
        proc = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
                               "--toggle-collect=functools_reduce", "--callgrind-out-file=/dev/null",
                               sys.executable, "-c", DRIVER, scenario, part], env=env, cwd=cwd, capture_output=True,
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
            run, n = count(args.scenario, "run", pypath)
            build, _ = count(args.scenario, "build", pypath)
            results.append(run - build)
            print(f"{label:<24} run {run / 1e9:6.3f} G instructions = start-up (building the cores) "
                  f"{build / 1e9:6.3f} G + loop {(run - build) / 1e9:6.3f} G ({(run - build) / n / 1e3:6.1f} k per tick, "
                  f"{n} ticks)", flush=True)
    if len(results) == 2:
        print(f"loop: this / baseline = {results[0] / results[1]:.3f}")


if __name__ == "__main__":
    main()
