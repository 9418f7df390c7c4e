"""Wall time per MPC step: HiGHS SCP (this implementation) vs the same problem in do-mpc; room scaling.

Usage:  python benchmarks/bench_mpc.py [--instances DIR] [--no-dompc] [--max-instances N]
                                       [--rooms 5 20 50] [--dompc-rooms 5 20]

* Instance set: the recorded instances (tests/mpc/instances/*.json), each solved the way the
  controller solves it in closed loop: warm-started from the previous plan shifted
  (meta["warm_plan"]); instances without one (the first decision of a day) start cold.
* do-mpc: ``thermalsim.control.mpc.dompc.DoMpcReference`` - do_mpc.model.Model("discrete") with
  the composed 10-min map, do_mpc.controller.MPC(n_horizon=H, t_step=600) with the same bounds,
  soft constraints and penalties; IPOPT (MUMPS, adaptive mu, tol 1e-8) started from the same plan.
  Both plans are scored by the same evaluator (problem.evaluate on the true model).
* Scaling: synthetic buildings of 5, 20, 50 rooms (zones of 5 equal-split rooms, the recorded
  winter-midday inputs tiled), cold solve and a warm re-solve of the shifted own plan.
"""
from __future__ import annotations

import argparse
import copy
import glob
import time
from pathlib import Path

import numpy as np

from thermalsim.control.mpc.controller import shift_plan
from thermalsim.control.mpc.problem import MpcProblem, Plan
from thermalsim.control.mpc.scp import ScpMpcSolver


def load(path: str) -> tuple[MpcProblem, Plan | None]:
    pb = MpcProblem.load(path)
    wp = pb.meta.get("warm_plan")
    warm = None if wp is None else Plan(np.array(wp["flow_m3_s"]), np.array(wp["supply_temp_c"]), np.array(wp["heater_duty"]))
    return pb, warm


def tiled(pb: MpcProblem, n_rooms: int) -> MpcProblem:
    """A copy of ``pb`` with ``n_rooms`` rooms in zones of len(pb rooms) equal-split rooms."""
    base = pb.n_rooms
    reps = -(-n_rooms // base)
    q = copy.deepcopy(pb)
    idx = [i % base for i in range(n_rooms)]
    q.room_params = {k: [v[i] for i in idx] for k, v in pb.room_params.items()}
    for name in ("t_low_c", "t_high_c", "t0_c", "delta0_k"):
        setattr(q, name, [getattr(pb, name)[i] for i in idx])
    q.occupancy = [pb.occupancy[i] for i in idx]
    q.channel_rooms = [list(range(z * base, min((z + 1) * base, n_rooms))) for z in range(reps)]
    q.zone_channels = [[z] for z in range(reps)]
    q.zone_min_flow_occupied_m3_s = [pb.zone_min_flow_occupied_m3_s[0]] * reps
    q.zone_max_flow_m3_s = [pb.zone_max_flow_m3_s[0]] * reps
    q.meta = {}
    q.validate()
    return q


def pct(x: list[float], p: float) -> float:
    return float(np.percentile(np.asarray(x), p))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", default=str(Path(__file__).resolve().parents[1] / "tests" / "mpc" / "instances"))
    ap.add_argument("--no-dompc", action="store_true")
    ap.add_argument("--max-instances", type=int, default=0, help="0 = all")
    ap.add_argument("--rooms", type=int, nargs="*", default=[5, 20, 50])
    ap.add_argument("--dompc-rooms", type=int, nargs="*", default=[5, 20])
    args = ap.parse_args()
    files = sorted(glob.glob(str(Path(args.instances) / "*.json")))
    if args.max_instances:
        files = files[::max(1, len(files) // args.max_instances)][:args.max_instances]
    solver: ScpMpcSolver | None = None
    dm = None
    t_h, t_d, agree = [], [], []
    print(f"{'instance':36s} {'HiGHS ms':>9s} {'it':>3s} {'J_HiGHS':>10s} {'do-mpc ms':>10s} {'J_do-mpc':>10s} {'diff %':>7s}")
    for f in files:
        pb, warm = load(f)
        if solver is None or not solver.matches(pb):
            solver = ScpMpcSolver(pb)
            solver.solve(pb, warm)           # first call syncs the static data (once per run)
        r = solver.solve(pb, warm)
        t_h.append(r.wall_s)
        line = f"{pb.name:36s} {r.wall_s * 1e3:9.1f} {r.iterations:3d} {r.evaluation.objective:10.3f}"
        if not args.no_dompc:
            from thermalsim.control.mpc.dompc import DoMpcReference
            from thermalsim.control.mpc.reference import standard_starts
            if dm is None:
                t0 = time.perf_counter()
                dm = DoMpcReference(pb)
                print(f"(do-mpc model + MPC setup: {time.perf_counter() - t0:.1f} s, once)", flush=True)
            start = warm if warm is not None else standard_starts(pb)["cold"]
            rd = dm.solve(pb, start)
            t_d.append(rd.wall_s)
            j_h, j_d = r.evaluation.objective, rd.objective
            diff = (j_h - j_d) / abs(j_d) if abs(j_d) > 1e-3 else 0.0
            agree.append(diff)
            line += f" {rd.wall_s * 1e3:10.1f} {j_d:10.3f} {100 * diff:+7.2f}" + ("" if rd.success else "  (do-mpc: not converged)")
        print(line, flush=True)
    print(f"\nHiGHS SCP per step: median {np.median(t_h) * 1e3:.1f} ms, p95 {pct(t_h, 95) * 1e3:.1f} ms over {len(t_h)} instances")
    if t_d:
        print(f"do-mpc (CasADi + IPOPT) per step: median {np.median(t_d) * 1e3:.1f} ms, p95 {pct(t_d, 95) * 1e3:.1f} ms")
        print(f"ratio do-mpc / HiGHS: median {np.median(t_d) / np.median(t_h):.1f}x, p95 {pct(t_d, 95) / pct(t_h, 95):.1f}x, "
              f"per instance median {np.median(np.asarray(t_d) / np.asarray(t_h)):.1f}x")
        a = np.asarray(agree)
        print(f"objective: HiGHS within +-1 % of do-mpc on {int(np.sum(np.abs(a) <= 0.01))}/{a.size} instances, "
              f"HiGHS better by > 1 % on {int(np.sum(a < -0.01))}, worse by > 1 % on {int(np.sum(a > 0.01))}; "
              f"median diff {100 * np.median(a):+.2f} %")
    base, warm = load(str(Path(args.instances) / "winter-ns-1200-midday.json"))
    print("\nscaling (winter midday inputs tiled; zones of 5 equal-split rooms)")
    for n in args.rooms:
        pb = tiled(base, n)
        t0 = time.perf_counter()
        s = ScpMpcSolver(pb)
        build = time.perf_counter() - t0
        rc = s.solve(pb, None)
        rw = s.solve(pb, shift_plan(rc.plan))
        line = (f"  {n:3d} rooms: HiGHS build {build:6.2f} s, cold {rc.wall_s:6.2f} s ({rc.iterations} it, {rc.status}), "
                f"warm {rw.wall_s * 1e3:7.1f} ms ({rw.iterations} it, {rw.status}), J = {rw.evaluation.objective:.2f} kWh")
        if not args.no_dompc and n in args.dompc_rooms:
            from thermalsim.control.mpc.dompc import DoMpcReference
            t0 = time.perf_counter()
            d = DoMpcReference(pb)
            dbuild = time.perf_counter() - t0
            rdw = d.solve(pb, shift_plan(rc.plan))
            line += (f" | do-mpc setup {dbuild:6.1f} s, warm {rdw.wall_s * 1e3:8.1f} ms, J = {rdw.objective:.2f} kWh, "
                     f"ratio {rdw.wall_s / rw.wall_s:.1f}x")
        print(line, flush=True)


if __name__ == "__main__":
    main()
