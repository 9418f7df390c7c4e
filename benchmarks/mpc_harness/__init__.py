"""MPC reference and benchmark harness, shared by benchmarks/ and tests/mpc/ (not installed).

* ``reference``: the same NLP in CasADi + IPOPT (best of several starts), the quality reference;
* ``dompc``: the same problem in do-mpc, the speed reference (optional dependency);
* ``make_instances``: records MPC instances (problem + warm start) from real in-process runs;
* ``replay_day``: solves a recorded day's decisions again in order, with carried bases, an option
  beside the defaults (docs/mpc.md §5.5);
* ``make_ipopt_reference``: writes tests/mpc/ipopt_reference.json.

A run needs none of this: the installed package keeps only what a controller uses
(thermalsim/control/mpc). Tests import it by putting ``benchmarks/`` on ``sys.path``
(tests/mpc/conftest.py); the benchmark scripts sit beside it.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from thermalsim.control.mpc.problem import MpcProblem, Plan, StaticData, static_data
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver

REPO = Path(__file__).resolve().parents[2]
INSTANCE_DIR = REPO / "tests" / "mpc" / "instances"
IPOPT_REFERENCE = REPO / "tests" / "mpc" / "ipopt_reference.json"


def warm_plan_of(pb: MpcProblem) -> Plan | None:
    """The warm start recorded with an instance (the previous plan shifted), if any."""
    wp = pb.meta.get("warm_plan")
    if wp is None:
        return None
    return Plan(np.array(wp["flow_m3_s"]), np.array(wp["supply_temp_c"]), np.array(wp["heater_duty"]))


def load_instance(name_or_path: str | Path) -> tuple[MpcProblem, Plan | None]:
    """A recorded instance (by name in tests/mpc/instances or by path) and its warm start."""
    p = Path(name_or_path)
    if not p.suffix:
        p = INSTANCE_DIR / f"{name_or_path}.json"
    pb = MpcProblem.load(p)
    return pb, warm_plan_of(pb)


def started_solver(name_or_path: str | Path, comfort_mode: str | None = None,
                   options: ScpOptions | None = None) -> tuple[MpcProblem, ScpSolver, StaticData, Plan]:
    """A recorded instance with an SCP solver at its start point: (problem, solver, static data,
    start iterate) - what the LP-level tests linearise and assemble from. ``comfort_mode``
    overrides the instance's ``occupant_heat_comfort``."""
    pb, warm = load_instance(name_or_path)
    if comfort_mode:
        pb.occupant_heat_comfort = comfort_mode
    solver = ScpSolver(pb) if options is None else ScpSolver(pb, options)
    sd = static_data(pb)
    return pb, solver, sd, solver._start(pb, sd, warm)


def tiled_pair(pb: MpcProblem, warm: Plan, n_rooms: int) -> tuple[MpcProblem, Plan]:
    """The instance tiled to ``n_rooms`` rooms (``tiled``) and its warm start tiled alike: each zone's
    channel flow, the rooms' heater duties, the same supply temperature (bench_mpc.py's scaling runs)."""
    reps = -(-n_rooms // pb.n_rooms)
    q = tiled(pb, n_rooms)
    idx = [i % pb.n_rooms for i in range(n_rooms)]
    wq = Plan(np.tile(np.asarray(warm.flow_m3_s, float), (reps, 1))[:len(q.channel_rooms)],
              np.asarray(warm.supply_temp_c, float), np.asarray(warm.heater_duty, float)[idx])
    return q, wq


def tiled(pb: MpcProblem, n_rooms: int) -> MpcProblem:
    """A copy of ``pb`` with ``n_rooms`` rooms in zones of len(pb rooms) equal-split rooms (scaling runs)."""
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
