"""Per-run start-up in a long-lived worker process: a Dask worker runs thousands of campaign runs.

One child process per runtime runs ``--runs`` campaign runs one after the other, exactly as a
worker does (``thermalsim.campaign.runner.execute_run``: scenario text -> in-process run with
the streaming KPIs -> kpis.json), on runs of the paper's winter campaign that differ in day,
strategy, error level and pattern (every ``--stride``-th non-MPC run in plan order, so the
per-process caches see different inputs). Per run it measures process CPU time [s]:

  total     what execute_run took (the run's cost.json ``cpu_total_s``)
  start-up  parsing the scenario, setting up the streaming KPIs and building every service core
            (weather file, occupancy pool and assignment, recorder) - before tick 0
  rest      total - start-up: the tick loop, the recording's finish and the KPI document

and prints the first run (a fresh process: imports, files read, pools built) beside the median
of the later ones (what a warm worker pays per run). ``--baseline-ref`` measures a git ref the
same way, its files laid out as the installed package (``bench_sim_speed.build_overlay``).
The machine may be shared: CPU time is the figure; wall time is printed beside it.

    python benchmarks/bench_worker_startup.py [--runs 12] [--stride 37] [--baseline-ref REF]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sim_speed import build_overlay  # noqa: E402

DRIVER = r'''
import json, sys, time
from importlib import resources
n_runs, stride, campaign = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
c0 = time.process_time()
import thermalsim.campaign.runner as runner
import thermalsim.runtime.plan as plan_mod
import thermalsim.scenario as scenario_mod
from thermalsim.campaign.plan import load_campaign
imports_s = time.process_time() - c0
c = load_campaign(resources.files("thermalsim.deploy") / "campaigns" / f"{campaign}.toml")
specs = [r for r in c.runs if not r.strategy.startswith("mpc")][::stride][:n_runs]
startup = [0.0]

def counted(fn):
    def wrapper(*args, **kwargs):
        t0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            startup[0] += time.process_time() - t0
    return wrapper

# the start-up parts execute_run calls (it imports scenario_from_text at call time)
plan_mod.Plan.make_core = counted(plan_mod.Plan.make_core)
scenario_mod.scenario_from_text = counted(scenario_mod.scenario_from_text)
runner.streaming_kpis_for = counted(runner.streaming_kpis_for)
rows = []
for spec in specs:
    startup[0] = 0.0
    w0 = time.perf_counter()
    out = runner.execute_run(c.scenario_text(spec), spec.key, keep_mcap="none")
    if not out.ok:
        raise SystemExit(f"{spec.key} failed: {out.reason}")
    rows.append({"key": spec.key, "total_s": out.cost["cpu_total_s"], "startup_s": startup[0],
                 "wall_s": time.perf_counter() - w0})
print("RESULT " + json.dumps({"imports_s": imports_s, "rows": rows}))
'''


def measure(pythonpath: str | None, runs: int, stride: int, campaign: str) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    with tempfile.TemporaryDirectory() as cwd:
        proc = subprocess.run([sys.executable, "-c", DRIVER, str(runs), str(stride), campaign], env=env, cwd=cwd,
                              capture_output=True, text=True)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"worker failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(line[len("RESULT "):])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=12, help="runs in the one worker process")
    ap.add_argument("--stride", type=int, default=37, help="take every n-th non-MPC run of the campaign")
    ap.add_argument("--campaign", default="paper-winter")
    ap.add_argument("--baseline-ref", default=None, help="git ref to measure the same way")
    args = ap.parse_args()
    runtimes: list[tuple[str, str | None]] = [("this checkout", None)]
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline_ref:
            runtimes.append((f"baseline {args.baseline_ref}", str(build_overlay(args.baseline_ref, Path(tmp) / "b"))))
        results = {label: measure(path, args.runs, args.stride, args.campaign) for label, path in runtimes}
    print(f"{args.campaign}: {args.runs} non-MPC runs in one process (every {args.stride}th), "
          f"load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; CPU seconds")
    print(f"{'runtime':<22}{'imports':>8} | {'first run':>9}{'start-up':>9} | {'later runs (median)':>20}"
          f"{'start-up':>9}{'rest':>7}{'wall':>7}")
    for label, res in results.items():
        rows = res["rows"]
        first, later = rows[0], rows[1:]
        med = {k: statistics.median(r[k] for r in later) for k in ("total_s", "startup_s", "wall_s")}
        print(f"{label:<22}{res['imports_s']:8.3f} | {first['total_s']:9.3f}{first['startup_s']:9.3f} | "
              f"{med['total_s']:20.3f}{med['startup_s']:9.3f}{med['total_s'] - med['startup_s']:7.3f}"
              f"{med['wall_s']:7.3f}")
    for label, res in results.items():
        print(f"{label}: per run start-up " + " ".join(f"{r['startup_s']:.3f}" for r in res["rows"]))


if __name__ == "__main__":
    main()
