"""The optional SCP paths of docs/mpc.md §3 ("fewer and smaller LPs"): move-blocking (its blocks by
hand, the LP it builds equals the declared Pyomo model, the plans it returns hold every block), the
early stops (skipping a start-point LP for a feasible warm start, stopping at a rejected step near
the optimum) and the relative tolerance, each against the recorded IPOPT optimum of the instances."""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.sparse import csc_matrix

from mpc_harness import load_instance, started_solver
from thermalsim.control.mpc.problem import static_data
from thermalsim.control.mpc.pyomo_model import PyomoLp
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver, block_mean, move_blocks

def _matrix(lp, lay) -> csc_matrix:
    a = csc_matrix((lp.a_value, lp.a_index, lp.a_start), shape=(lay.n_rows, lay.n_cols)).copy()
    a.data[np.abs(a.data) < 1e-9] = 0.0          # HiGHS drops |a_ij| < 1e-9 (small_matrix_value) on both paths
    a.eliminate_zeros()
    return a


REFERENCE = json.loads((Path(__file__).parent / "ipopt_reference.json").read_text(encoding="utf-8"))


def test_move_blocks_hold_within_the_clock_hour_and_end_where_a_bound_changes() -> None:
    """Hand case: 8 steps, clock hours start at steps 0, 3 and 6, the first 2 steps fine; the zone's
    occupied minimum flow starts at step 4 and the heater bound at step 5."""
    h = 8
    new_block = np.zeros(h, dtype=bool)
    new_block[[0, 3, 6]] = True
    flow_lo = np.zeros((1, h))
    flow_lo[0, 4:] = 0.236
    heater_ub = np.zeros((2, h))
    heater_ub[1, 5:] = 1.0
    sd = SimpleNamespace(new_block=new_block, flow_lo=flow_lo, flow_hi=np.full((1, h), 4.0), heater_ub=heater_ub)
    v_free, s_free = move_blocks(sd, fine_steps=2)        # type: ignore[arg-type]  # the fields move_blocks reads
    # step k = 1..7 may differ from k-1: k=1 (fine), k=3 and 6 (hour), k=4 (flow bound changes)
    assert v_free.tolist() == [[True, False, True, True, False, True, False]]
    assert s_free.tolist() == [[True, False, True, False, False, True, False],
                               [True, False, True, False, True, True, False]]
    a = np.array([[1.0, 2.0, 3.0, 5.0, 7.0, 9.0, 4.0, 6.0]])
    assert block_mean(a, v_free).tolist() == [[1.0, 2.5, 2.5, 5.0, 8.0, 8.0, 5.0, 5.0]]


@pytest.mark.parametrize("name,mode", [("winter-ns-1200-midday", None), ("winter-sa-0900-morning", "robust"),
                                       ("summer-sa-1200-midday", None)])
def test_move_blocking_lp_equals_the_declared_pyomo_lp(name: str, mode: str | None) -> None:
    pb, solver, sd, it = started_solver(name, mode, ScpOptions(block_after_steps=12))
    assert "vhold" in solver.layout.rows
    pyomo = PyomoLp(pb, solver.layout)
    for radius in (None, 0.125):
        x = solver.numbers(pb, sd, it, radius)
        a, b = solver.layout.assemble(x), pyomo.lp_arrays(x)
        for field in ("col_cost", "col_lower", "col_upper", "row_lower", "row_upper"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=1e-12, err_msg=field)
        diff = abs(_matrix(a, solver.layout) - _matrix(b, solver.layout))
        assert diff.nnz == 0 or diff.max() <= 1e-12
        assert a.offset == pytest.approx(b.offset, abs=1e-12)


@pytest.mark.parametrize("name", ["winter-sa-0900-morning", "summer-ns-1700-afternoon"])
def test_move_blocked_plans_hold_every_block_and_stay_near_the_optimum(name: str) -> None:
    pb, warm = load_instance(name)
    # at the tolerance move-blocking was measured with (docs/mpc.md §5.4): with the seventh round's 3e-5 the
    # blocked scheme stops on winter-sa-0900-morning with a comfort slack of 3.5e-6 K
    solver = ScpSolver(pb, ScpOptions(block_after_steps=12, tol_rel=1e-5))
    res = solver.solve(pb, warm)
    assert res.status == "ok"
    v_free, s_free = move_blocks(static_data(pb), 12)
    np.testing.assert_array_equal(res.plan.flow_m3_s, block_mean(res.plan.flow_m3_s, v_free))
    np.testing.assert_array_equal(res.plan.heater_duty, block_mean(res.plan.heater_duty, s_free))
    assert res.evaluation.max_violation <= 1e-6
    # a restriction of the problem: not below the optimum (beyond the 1 % a local method spreads), and on
    # these two instances measured +1.5 % and +2.7 % above it (docs/mpc.md §3, move-blocking)
    best = REFERENCE[name]["best_objective"]
    assert 0.99 * best <= res.evaluation.objective <= 1.05 * best


@pytest.mark.parametrize("option", [dict(skip_feasible_polish=True), dict(stop_on_reject=True), dict(tol_rel=1e-4),
                                    dict(polish_first=False)])
@pytest.mark.parametrize("name", ["winter-sa-1200-midday", "summer-ns-1200-midday", "summer-sa-2100-evening",
                                  "winter-ns-0700-before-arrival"])
def test_early_stops_stay_within_1pct_of_the_recorded_ipopt_optimum(option: dict, name: str) -> None:
    pb, warm = load_instance(name)
    res = ScpSolver(pb, ScpOptions(**option)).solve(pb, warm)
    assert res.status == "ok"
    ref = REFERENCE[name]
    assert res.evaluation.max_violation <= max(1e-6, ref["best_violation"] + 1e-6)
    assert res.evaluation.objective <= 1.01 * ref["best_objective"] + 1e-3


def test_stop_on_reject_never_solves_more_lps_than_the_full_scheme() -> None:
    """On an instance whose scheme rejects steps near its optimum (summer evening), the early stop
    saves LPs; the count is deterministic (no clock involved)."""
    pb, warm = load_instance("summer-sa-2100-evening")
    full = ScpSolver(pb).solve(pb, warm)
    early_solver = ScpSolver(pb, ScpOptions(stop_on_reject=True))
    a, b = early_solver.solve(pb, warm), early_solver.solve(pb, warm)
    assert a.lp_solves <= full.lp_solves
    assert (a.lp_solves, a.evaluation.objective) == (b.lp_solves, b.evaluation.objective)


def test_a_bad_block_option_is_refused() -> None:
    pb, _ = load_instance("winter-ns-1200-midday")
    with pytest.raises(ValueError, match="block_after_steps"):
        ScpSolver(pb, ScpOptions(block_after_steps=-1))
    with pytest.raises(ValueError, match="certificate"):
        ScpSolver(pb, ScpOptions(block_after_steps=12, certificate=True))
