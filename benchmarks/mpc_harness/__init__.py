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
from typing import Any

import numpy as np

from thermalsim.control.mpc.problem import MpcProblem, Plan, StaticData, static_data
from thermalsim.control.mpc.scp import ScpOptions, ScpResult, ScpSolver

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


def next_problem(pb: MpcProblem, res: ScpResult) -> MpcProblem:
    """The decision 10 min after ``pb`` under perfect prediction: the plan's state after one step
    (integrated room temperature and occupied-region offset), the forecasts moved one step (the
    last repeated), the supply temperature held if the next decision is not on the hour - what the
    LP-level tests need to carry a basis from one decision to the next."""
    q = copy.deepcopy(pb)
    ev = res.evaluation
    q.t0_c = [float(x) for x in ev.t_c[:, 1]]
    q.delta0_k = [float(x) for x in ev.delta_k[:, 1]]
    q.t_out_c = list(pb.t_out_c[1:]) + [pb.t_out_c[-1]]
    q.occupancy = [list(o[1:]) + [o[-1]] for o in pb.occupancy]
    q.u_phase_steps = (pb.u_phase_steps + 1) % pb.u_period_steps
    q.u_hold_c = float(res.plan.supply_temp_c[0]) if q.u_phase_steps != 0 else None
    return q


def lp_optimum(solver: ScpSolver, lp: Any, basis: tuple[Any, Any] | None = None,
               simplex_strategy: int | None = None) -> float:
    """The optimal objective value of the whole LP ``lp`` (an assembled ``HighsLpArrays``, every
    row; the LP's own units, docs/mpc.md §1) solved by a fresh HiGHS instance of ``solver``, from
    ``basis`` (column and row status codes) or from scratch (``None``); asserts HiGHS reports
    optimal - the reference the LP-level tests compare a reduced or warm-started LP against."""
    import highspy

    hs = solver._new_highs()
    if simplex_strategy is not None:
        hs.setOptionValue("simplex_strategy", simplex_strategy)
    lay = solver.layout
    hs.passModel(lay.n_cols, lay.n_rows, int(lp.a_index.size), 1, 1, lp.offset, lp.col_cost, lp.col_lower,
                 lp.col_upper, lp.row_lower, lp.row_upper, lp.a_start, lp.a_index, lp.a_value, solver._continuous)
    if basis is not None:
        hs.setBasis(solver._basis(*basis))
    hs.run()
    assert hs.getModelStatus() == highspy.HighsModelStatus.kOptimal, hs.getModelStatus()
    return float(hs.getInfo().objective_function_value)


def next_decision_started(solver: ScpSolver, pb: MpcProblem, res: ScpResult
                          ) -> tuple[MpcProblem, StaticData, Plan]:
    """The decision after ``pb`` (``next_problem``) at its start point, warm from ``res``'s plan
    shifted as the controller shifts it: (problem, static data, start iterate) - where the tests of
    carried bases (``res.lp_points``) assemble the next decision's LPs."""
    from thermalsim.control.mpc.controller import shift_plan

    nxt = next_problem(pb, res)
    sd = static_data(nxt)
    return nxt, sd, solver._start(nxt, sd, shift_plan(res.plan))
