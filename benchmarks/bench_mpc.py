"""Wall time per MPC step: HiGHS SCP (this implementation) vs IPOPT on the same NLP; room scaling.

Usage:  python benchmarks/bench_mpc.py [--instances tests/mpc/instances] [--no-ipopt] [--rooms 5 20 50]

* Instance set: the recorded instances (tests/mpc/instances/*.json), each solved the way the
  controller solves it in closed loop: warm-started from the previous plan shifted
  (meta["warm_plan"]); instances without one (the first decision of a day) are solved cold.
* Reference: the same NLP (reference.py, CasADi + IPOPT/MUMPS) warm-started from the same plan.
  do-mpc itself is NOT wired in yet (see docs/mpc.md, "Open items"); IPOPT-through-CasADi on
  the identical NLP is the comparison printed here.
* Scaling: synthetic buildings of 5, 20, 50 rooms (zones of 5 equal-split rooms, the recorded
  winter-midday inputs tiled), cold solve and a warm re-solve of the shifted plan.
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
    ap.add_argument("--no-ipopt", action="store_true")
    ap.add_argument("--rooms", type=int, nargs="*", default=[5, 20, 50])
    args = ap.parse_args()
    files = sorted(glob.glob(str(Path(args.instances) / "*.json")))
    solver: ScpMpcSolver | None = None
    t_h, t_i, gaps = [], [], []
    print(f"{'instance':36s} {'HiGHS ms':>9s} {'it':>3s} {'J_HiGHS':>10s} {'IPOPT ms':>9s} {'J_IPOPT':>10s} {'gap %':>7s}")
    for f in files:
        pb, warm = load(f)
        if solver is None or not solver.matches(pb):
            solver = ScpMpcSolver(pb)
        r = solver.solve(pb, warm)
        t_h.append(r.wall_s)
        line = f"{pb.name:36s} {r.wall_s * 1e3:9.1f} {r.iterations:3d} {r.evaluation.objective:10.3f}"
        if not args.no_ipopt:
            from thermalsim.control.mpc.reference import IpoptReference, standard_starts
            ref = IpoptReference(pb)
            start = warm if warm is not None else standard_starts(pb)["cold"]
            ri = ref.solve(start, "warm" if warm is not None else "cold")
            t_i.append(ri.wall_s)
            gap = r.evaluation.objective / ri.evaluation.objective - 1.0 if abs(ri.evaluation.objective) > 1e-3 else 0.0
            gaps.append(gap)
            line += f" {ri.wall_s * 1e3:9.1f} {ri.evaluation.objective:10.3f} {100 * gap:7.2f}"
        print(line, flush=True)
    print(f"\nHiGHS SCP per step: median {np.median(t_h) * 1e3:.1f} ms, p95 {pct(t_h, 95) * 1e3:.1f} ms over {len(t_h)} instances")
    if t_i:
        print(f"IPOPT (same NLP, same start): median {np.median(t_i) * 1e3:.1f} ms, p95 {pct(t_i, 95) * 1e3:.1f} ms")
        print(f"ratio IPOPT/HiGHS: median {np.median(t_i) / np.median(t_h):.1f}x, p95 {pct(t_i, 95) / pct(t_h, 95):.1f}x")
        within = sum(g <= 0.01 for g in gaps)
        print(f"HiGHS objective within +1 % of this IPOPT start on {within}/{len(gaps)} instances "
              f"(median gap {100 * np.median(gaps):+.2f} %)")
    base, warm = load(str(Path(args.instances) / "winter-ns-1200-midday.json"))
    print("\nscaling (winter midday inputs tiled; zones of 5 equal-split rooms)")
    for n in args.rooms:
        pb = tiled(base, n)
        t0 = time.perf_counter()
        s = ScpMpcSolver(pb)
        build = time.perf_counter() - t0
        rc = s.solve(pb, None)
        rw = s.solve(pb, shift_plan(rc.plan))
        print(f"  {n:3d} rooms: build {build:6.2f} s, cold {rc.wall_s:6.2f} s ({rc.iterations} it), "
              f"warm {rw.wall_s * 1e3:7.1f} ms ({rw.iterations} it), J = {rw.evaluation.objective:.2f} kWh", flush=True)


if __name__ == "__main__":
    main()
