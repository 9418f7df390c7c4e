"""Benchmark: what `thermalsim validate` / the checks before `thermalsim run` cost.

For the bundled winter day and the three synthetic own-data examples (5-min presence, hourly
PIR, 15-min UTC), times in this process: reading the source, building the pool (generated
strings + error matrix) with a cold and with a warm error-matrix cache, the candidate report,
and the assignment. CPU time of this process is the primary figure (the machine may be
shared); wall time beside it. Each step is repeated ``--repeat`` times, median reported.

Usage::

    python benchmarks/bench_preflight.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from importlib import resources
from pathlib import Path

from thermalsim.occupancy.setup import candidate_report, scenario_assignment, scenario_pool, source_days
from thermalsim.scenario import load_scenario

EXAMPLES = Path(str(resources.files("thermalsim") / "data" / "examples" / "own-occupancy"))
SCENARIOS = {
    "bundled (winter-day)": "winter-day",
    "5-min presence": str(EXAMPLES / "synthetic-presence-5min-10pct.toml"),
    "hourly PIR": str(EXAMPLES / "synthetic-pir-hourly-10pct.toml"),
    "15-min UTC": str(EXAMPLES / "synthetic-presence-15min-utc-10pct.toml"),
}


def timed(fn, repeat: int) -> tuple[float, float, object]:
    cpu, wall, out = [], [], None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return statistics.median(cpu), statistics.median(wall), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="repetitions per step (median reported)")
    args = ap.parse_args()
    print(f"{'scenario':22s} {'step':28s} {'CPU [s]':>8s} {'wall [s]':>8s}")
    for label, ref in SCENARIOS.items():
        sc = load_scenario(ref)
        steps = []
        cpu, wall, _ = timed(lambda: source_days(sc), args.repeat)
        steps.append(("read source", cpu, wall))
        cold = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                c0, w0 = time.process_time(), time.perf_counter()
                scenario_pool(sc, cache_dir=tmp)
                cold.append((time.process_time() - c0, time.perf_counter() - w0))
        steps.append(("pool, cold cache", statistics.median(c for c, _ in cold), statistics.median(w for _, w in cold)))
        with tempfile.TemporaryDirectory() as tmp:
            scenario_pool(sc, cache_dir=tmp)
            cpu, wall, pool = timed(lambda: scenario_pool(sc, cache_dir=tmp), args.repeat)
        steps.append((f"pool, warm cache (n = {len(pool.pool)})", cpu, wall))
        cpu, wall, _ = timed(lambda: candidate_report(sc, pool), args.repeat)
        steps.append(("candidate report (5 levels)", cpu, wall))
        cpu, wall, _ = timed(lambda: scenario_assignment(sc, pool), args.repeat)
        steps.append(("assignment", cpu, wall))
        for name, c, w in steps:
            print(f"{label:22s} {name:28s} {c:8.3f} {w:8.3f}")


if __name__ == "__main__":
    main()
