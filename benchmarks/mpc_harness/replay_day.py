"""Replay the decisions of a recorded closed-loop day through the LP solver, in order, as the
controller would solve them: each decision warm-started from this replay's own previous plan
shifted one step and from its previous LP bases (``solve(..., previous_lp=...)``).

    python benchmarks/mpc_harness/replay_day.py DIR [--scp NAME=VALUE ...] [--against NAME=VALUE ...]

DIR holds every decision of one day (``make_instances.py --every 1``). The problems (initial
states, forecasts, holds) are those the real closed loop produced with the solver that recorded
them, so a replay is open-loop: it measures the solver on a realistic decision sequence (LPs,
simplex iterations, CPU per decision, objective of each plan on the true model) without running
the plant, and quickly; the closed-loop effect of an option is measured with bench_mpc_days.py.

``--against``: a second option set solved on the same decisions in the same process (default:
the defaults), so the two columns are measured side by side; the objective difference per
decision is the relative difference of the two plans' true objectives.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from thermalsim.control.mpc.controller import shift_plan  # noqa: E402
from thermalsim.control.mpc.problem import MpcProblem  # noqa: E402
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver  # noqa: E402


def parse_options(items: list[str]) -> ScpOptions:
    """``ScpOptions`` with NAME=VALUE overrides (values as Python literals or bare strings)."""
    import ast
    kw = {}
    for item in items:
        name, _, raw = item.partition("=")
        try:
            kw[name] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            kw[name] = raw
    return replace(ScpOptions(), **kw)


def load_day(folder: Path) -> list[MpcProblem]:
    return [MpcProblem.load(p) for p in sorted(folder.glob("*.json"))]


def replay(problems: list[MpcProblem], opt: ScpOptions) -> list[dict]:
    """Solve the decisions in order; per decision: counts, CPU and the plan's true objective."""
    solver = None
    res = None
    rows = []
    for pb in problems:
        if solver is None or not solver.matches(pb):
            solver = ScpSolver(pb, opt)
            res = None
        warm = shift_plan(res.plan) if res is not None else None
        c0 = time.process_time()
        res = solver.solve(pb, warm, res.lp_points if res is not None else None)
        cpu = time.process_time() - c0
        rows.append(dict(name=pb.name, objective=res.evaluation.objective, energy=res.evaluation.energy_kwh,
                         lps=res.lp_solves, simplex=res.simplex_iterations, cpu_ms=cpu * 1e3,
                         highs_ms=res.highs_run_cpu_s * 1e3, status=res.status,
                         heater_duty_sum=float(np.sum(res.plan.heater_duty)),
                         heater_fractional=int(np.sum((res.plan.heater_duty > 1e-6) & (res.plan.heater_duty < 1 - 1e-6)))))
    return rows


def summary(rows: list[dict]) -> str:
    cpu = np.array([r["cpu_ms"] for r in rows])
    hi = np.array([r["highs_ms"] for r in rows])
    return (f"CPU ms median {np.median(cpu):6.1f} p95 {np.percentile(cpu, 95):6.1f} sum {cpu.sum() / 1e3:6.2f} s "
            f"(HiGHS {hi.sum() / 1e3:5.2f} s); LP/dec {np.mean([r['lps'] for r in rows]):5.2f}; "
            f"simplex/dec {np.mean([r['simplex'] for r in rows]):6.1f}; "
            f"heater fractional/plan {np.mean([r['heater_fractional'] for r in rows]):5.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--scp", nargs="*", default=[])
    ap.add_argument("--against", nargs="*", default=[])
    ap.add_argument("--per-decision", action="store_true")
    args = ap.parse_args()
    problems = load_day(Path(args.folder))
    a = replay(problems, parse_options(args.against))
    b = replay(problems, parse_options(args.scp))
    print(f"{len(problems)} decisions from {args.folder}")
    print(f"against {args.against or 'defaults'}: {summary(a)}")
    print(f"option  {args.scp or 'defaults'}: {summary(b)}")
    rel = np.array([(rb["objective"] - ra["objective"]) / max(abs(ra["objective"]), 1e-9) * 100 for ra, rb in zip(a, b)])
    print(f"objective option vs against: median {np.median(rel):+.4f} %, worst {rel.max():+.4f} %, best {rel.min():+.4f} %")
    if args.per_decision:
        for ra, rb, d in zip(a, b, rel):
            print(f"{ra['name']:<32} {ra['lps']:3d} {ra['simplex']:5d} {ra['cpu_ms']:7.1f} | {rb['lps']:3d} {rb['simplex']:5d} "
                  f"{rb['cpu_ms']:7.1f} | {d:+.4f} %  {ra['heater_fractional']:3d} {rb['heater_fractional']:3d}")


if __name__ == "__main__":
    main()
