"""Where a closed-loop MPC day's CPU goes: the span ``bench_mpc_days.py`` counts (``run_inprocess``
of one day), split exactly (exclusive CPU per part, ``time.process_time`` spans, not sampled), plus
what a process spends outside it.

    python benchmarks/mpc_harness/day_breakdown.py [--day 2016-01-15] [--controllers mpc-ns,mpc-sa]
                                                   [--repeat 2] [--options 'NAME = VALUE;...']

Each controller's day runs ``--repeat`` times in this process (the first run of a process pays the
imports and caches a later day of a campaign worker does not). Parts of the counted span:

* imports during the run (modules first imported inside it: service cores, the MPC, highspy, ...);
* service construction (each core's ``__init__``: the occupancy pool, the weather, the building);
* MPC: the solver's construction (``ScpSolver``: LP layout, sparsity pattern, two HiGHS instances),
  the problem built from the observation, the first decision, the warm decisions with more than
  ``HEAVY_LPS`` LPs (the morning ramp-ups) and the other warm decisions, each split into HiGHS's
  ``run()`` (``ScpResult.highs_run_cpu_s``) and the Python around it;
* each service's own stepping (plant, SPOT agents, occupancy, weather, logger, the controller
  service outside its controller's ``decide``), the finish (the MCAP file written) and the
  in-process loop (routing, encoding = validation of every message).

Outside the counted span: the interpreter and the harness's imports (before), the recording read
and the KPIs (after, ``load_run`` + ``compute_kpis``). Wrapping adds ~1 us per wrapped call; the
parts are exclusive, so they add up to the span (the "sum" line checks it). The machine may be
shared: CPU time is the figure, wall time a diagnostic. Exact measurement only: the run is the
same run (the wrappers do not change any argument or result).
"""
from __future__ import annotations

import argparse
import builtins
import importlib
import os
import resource
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable

_CPU_AT_START = resource.getrusage(resource.RUSAGE_SELF)
_CPU0 = _CPU_AT_START.ru_utime + _CPU_AT_START.ru_stime

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

_c = time.process_time()
import numpy as np  # noqa: E402

from bench_mpc_days import DAYS, scenario_text  # noqa: E402
from thermalsim.metrics.kpis import compute_kpis  # noqa: E402
from thermalsim.recording.reader import load_run  # noqa: E402
from thermalsim.runtime import inprocess, plan as plan_mod, stepper as stepper_mod  # noqa: E402
from thermalsim.scenario import scenario_from_text  # noqa: E402
HARNESS_IMPORT_CPU_S = time.process_time() - _c

HEAVY_LPS = 6      # a warm decision with more LPs than this is a "heavy" one (docs/mpc.md §5.6)


class Spans:
    """Exclusive CPU seconds per part: a part's time minus the time of the parts nested in it."""

    def __init__(self) -> None:
        self.excl: dict[str, float] = defaultdict(float)
        self.count: dict[str, int] = defaultdict(int)
        self._stack: list[list[Any]] = []

    def enter(self, part: str) -> None:
        self._stack.append([part, time.process_time(), 0.0])

    def leave(self, rename: str | None = None) -> float:
        part, start, nested = self._stack.pop()
        total = time.process_time() - start
        part = rename or part
        self.excl[part] += total - nested
        self.count[part] += 1
        if self._stack:
            self._stack[-1][2] += total
        return total

    def move(self, src: str, dst: str, seconds: float) -> None:
        """Re-book ``seconds`` of exclusive time from part ``src`` to part ``dst`` (HiGHS inside a decision)."""
        self.excl[src] -= seconds
        self.excl[dst] += seconds

    def wrap(self, owner: Any, attr: str, part: str | Callable[..., str]) -> None:
        fn = getattr(owner, attr)
        spans = self

        def wrapped(*a: Any, **kw: Any) -> Any:
            spans.enter(part(*a, **kw) if callable(part) else part)
            try:
                return fn(*a, **kw)
            finally:
                spans.leave()
        setattr(owner, attr, wrapped)


def instrument(spans: Spans, decisions: list[dict]) -> None:
    """Wrap the functions whose spans are the parts (module docstring)."""
    real_import = builtins.__import__
    real_import_module = importlib.import_module

    def timed_import(name: str, *a: Any, **kw: Any) -> Any:
        if name in sys.modules:
            return real_import(name, *a, **kw)
        spans.enter("imports during the run")
        try:
            return real_import(name, *a, **kw)
        finally:
            spans.leave()

    def timed_import_module(name: str, package: str | None = None) -> Any:
        if name in sys.modules:
            return real_import_module(name, package)
        spans.enter("imports during the run")
        try:
            return real_import_module(name, package)
        finally:
            spans.leave()
    builtins.__import__ = timed_import
    importlib.import_module = timed_import_module   # the services table's cores (runtime/plan.py)
    spans.wrap(plan_mod.Plan, "make_core", lambda self, name, *a, **kw: f"construct: {name.split('/')[0]}")
    spans.wrap(inprocess, "build_plan", "services table and graph (build_plan)")
    spans.wrap(stepper_mod.Stepper, "advance", lambda self, *a, **kw: f"step: {self.name.split('/')[0]}")
    spans.wrap(stepper_mod.Stepper, "finish", lambda self, *a, **kw: f"finish: {self.name.split('/')[0]}")
    from thermalsim.control.mpc import controller as ctl, scp
    spans.wrap(ctl, "problem_from_observation", "MPC: problem from the observation")
    spans.wrap(scp.ScpSolver, "__init__", "MPC: ScpSolver construction")
    real_decide = ctl.MpcController.decide

    def decide(self: Any, obs: Any) -> Any:
        first = self.decisions == 0
        spans.enter("MPC decision")
        try:
            return real_decide(self, obs)
        finally:
            res = self.last_result
            lps = int(res.lp_solves) if res is not None else 0
            kind = "first" if first else ("heavy" if lps > HEAVY_LPS else "rest")
            highs = float(res.highs_run_cpu_s) if res is not None else 0.0
            part = f"MPC: {kind} decision(s), Python"
            total = spans.leave(part)
            spans.move(part, f"MPC: {kind} decision(s), HiGHS run()", highs)
            decisions.append(dict(kind=kind, lps=lps, cpu_s=total, highs_s=highs))
    ctl.MpcController.decide = decide  # type: ignore[method-assign]


def one_day(date: str, ctrl: str, options: str, tmp: Path, spans: Spans, decisions: list[dict]) -> dict:
    season, weather = next((s, w) for s, d, w in DAYS if d == date)
    c0, w0 = time.process_time(), time.perf_counter()
    sc = scenario_from_text(scenario_text(season, date, weather, ctrl, options), tmp / f"{date}-{ctrl}.toml")
    scen_cpu = time.process_time() - c0
    spans.excl.clear()
    spans.count.clear()
    decisions.clear()
    c1, w1 = time.process_time(), time.perf_counter()
    spans.enter("in-process loop (routing, encoding = validation)")
    path = inprocess.run_inprocess(sc, tmp / f"{date}-{ctrl}.mcap", progress=False)
    spans.leave()
    counted, wall = time.process_time() - c1, time.perf_counter() - w1
    c2 = time.process_time()
    compute_kpis(load_run(path))
    kpi_cpu = time.process_time() - c2
    return dict(parts=dict(spans.excl), counts=dict(spans.count), decisions=list(decisions), counted=counted,
                wall=wall, scenario=scen_cpu, kpis=kpi_cpu, wall_all=time.perf_counter() - w0)


def report(date: str, ctrl: str, run_no: int, r: dict) -> None:
    d = r["decisions"]
    by = defaultdict(list)
    for x in d:
        by[x["kind"]].append(x)
    print(f"\n== {date} {ctrl}, run {run_no} of this process: counted CPU {r['counted']:.3f} s "
          f"(wall {r['wall']:.2f} s, diagnostic); load {os.getloadavg()[0]:.1f}")
    for kind in ("first", "heavy", "rest"):
        xs = by.get(kind, [])
        if xs:
            print(f"   {kind:<5} decisions: {len(xs):>3}, {np.mean([x['lps'] for x in xs]):5.1f} LPs each, "
                  f"{1e3 * np.mean([x['cpu_s'] for x in xs]):6.1f} ms mean, "
                  f"{1e3 * np.median([x['cpu_s'] for x in xs]):6.1f} ms median, "
                  f"{sum(x['cpu_s'] for x in xs):6.3f} s in all")
    total = sum(r["parts"].values())
    for part, s in sorted(r["parts"].items(), key=lambda kv: -kv[1]):
        if abs(s) >= 5e-4:
            print(f"   {part:<58}{s:8.3f} s {100 * s / r['counted']:5.1f} %  ({r['counts'].get(part, 0)} spans)")
    print(f"   {'sum of the parts (check: = counted)':<58}{total:8.3f} s")
    print(f"   outside the count: scenario parse {r['scenario']:.3f} s, recording read + KPIs {r['kpis']:.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--day", default="2016-01-15")
    ap.add_argument("--controllers", default="mpc-ns,mpc-sa")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each controller's day in this process")
    ap.add_argument("--options", default="", help="extra [controller.options] TOML lines, ';'-separated")
    args = ap.parse_args()
    print(f"process CPU before the harness's imports (interpreter start): {_CPU0:.3f} s; the harness's "
          f"imports (numpy, the runtime, the recording reader, KPIs): {HARNESS_IMPORT_CPU_S:.3f} s")
    spans, decisions = Spans(), []
    instrument(spans, decisions)
    options = "\n".join(filter(None, args.options.split(";")))
    with tempfile.TemporaryDirectory() as tmp:
        for ctrl in args.controllers.split(","):
            for k in range(args.repeat):
                report(args.day, ctrl, k + 1, one_day(args.day, ctrl, options, Path(tmp), spans, decisions))
    ru = resource.getrusage(resource.RUSAGE_SELF)
    print(f"\nprocess CPU in all: {ru.ru_utime + ru.ru_stime:.2f} s (shared machine: CPU is the figure)")


if __name__ == "__main__":
    main()
