"""Solve recorded MPC instances with whatever ``thermalsim`` is importable and print one JSON line
per decision: the worker behind ``bench_mpc.py --compare-commit`` (the same instances solved by an
earlier commit's solver, in its own process, with that commit's source tree first on PYTHONPATH).

    PYTHONPATH=<tree of a commit> python benchmarks/mpc_harness/solve_instances.py FILE ... [--rooms N]

Each decision: ``ScpSolver(problem).solve(problem, warm)`` on a solver already built for the
structure (one per structure, as a run has), CPU (process time) and wall time around ``solve``.
With ``--rooms N`` every instance is first tiled to N rooms (zones of 5 equal-split rooms, its warm
start tiled too), as bench_mpc.py's scaling runs do; instances without a warm start are skipped then.
With ``--in-loop`` the files are one closed-loop day's decisions in order and each is solved as the
controller solves it: warm-started from this run's previous plan shifted one step and from its LP
bases (``solve(problem, warm, previous_lp)``), not from the recorded warm start.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mpc_harness import load_instance, tiled_pair  # noqa: E402

from thermalsim.control.mpc.controller import shift_plan  # noqa: E402
from thermalsim.control.mpc.scp import ScpSolver  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--rooms", type=int, default=0, help="tile every instance to this many rooms (0: as recorded)")
    ap.add_argument("--in-loop", action="store_true", help="the files are one day's decisions in order: carry plans and bases")
    args = ap.parse_args()
    solvers: list[ScpSolver] = []
    previous = None
    for f in args.files:
        pb, warm = load_instance(Path(f))
        if args.in_loop:
            solver = next((s for s in solvers if s.matches(pb)), None) or ScpSolver(pb)
            solvers[:] = [solver]
            warm = shift_plan(previous.plan) if previous is not None else None
            c0, w0 = time.process_time(), time.perf_counter()
            res = solver.solve(pb, warm, previous.lp_points if previous is not None else None)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            previous = res
            print(json.dumps(dict(name=pb.name, file=str(f), cpu=cpu, wall=wall, lps=res.lp_solves,
                                  simplex=res.simplex_iterations, J=res.evaluation.objective, status=res.status)),
                  flush=True)
            continue
        if args.rooms:
            if warm is None:
                continue
            pb, warm = tiled_pair(pb, warm, args.rooms)
        solver = next((s for s in solvers if s.matches(pb)), None)
        if solver is None:
            solver = ScpSolver(pb)
            solvers.append(solver)
        c0, w0 = time.process_time(), time.perf_counter()
        res = solver.solve(pb, warm)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        print(json.dumps(dict(name=pb.name, file=str(f), cpu=cpu, wall=wall, lps=res.lp_solves,
                              simplex=res.simplex_iterations, J=res.evaluation.objective, status=res.status)),
              flush=True)


if __name__ == "__main__":
    main()
