"""Free rows left out of the LP HiGHS gets (``ScpOptions.drop_free_rows``, docs/mpc.md §3, §5.9): the LP
without its free rows (and their slack columns) has the full LP's optimum value, its solution meets every row
of the full LP, the duals and statuses come back in the full LP's order, and the rows are left out only at a
decision started from the previous decision's bases, where the SPOT fan is in the LP (the default)."""
from __future__ import annotations


import numpy as np
import pytest

from mpc_harness import load_instance, lp_optimum, next_decision_started, next_problem, started_solver
from thermalsim.control.mpc.controller import shift_plan
from thermalsim.control.mpc.problem import MpcProblem
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver



def _free(lp) -> np.ndarray:  # noqa: ANN001 - HighsLpArrays
    return ~np.isfinite(lp.row_lower) & ~np.isfinite(lp.row_upper)



@pytest.mark.parametrize("name", ["summer-sa-1200-midday", "summer-sa-0700-before-arrival", "winter-sa-1700-afternoon",
                                  "winter-ns-0900-morning"])
def test_the_lp_without_its_free_rows_has_the_full_lp_optimum(name: str) -> None:
    pb, solver, sd, it = started_solver(name)
    lay = solver.layout
    for radius in (None, 0.125):                           # the fixed-flow LP and a trust-region LP
        x = solver.numbers(pb, sd, it, radius)
        lp = lay.assemble(x)
        keep = ~_free(lp)
        assert 0 < np.count_nonzero(~keep)                 # there are free rows to leave out (hold rows at least)
        res, keep_end, cols = solver._solve_lp(solver._new_highs(), lp, keep, x, None)
        assert res.ok and np.array_equal(keep_end, keep)   # no row comes back: a free row is never violated
        assert res.objective == pytest.approx(lp_optimum(solver, lp), rel=1e-9, abs=1e-9)
        act = lay.activity(lp, res.col)                    # every row of the full LP holds at the solution
        assert max(np.max(lp.row_lower - act), np.max(act - lp.row_upper)) <= 1e-7
        assert np.array_equal(res.row_value, act)
        assert res.row_dual.shape == (lay.n_rows,) and np.all(res.row_dual[~keep] == 0.0)
        assert res.col_dual.shape == (lay.n_cols,)
        dropped = ~cols                                    # only slack columns of free rows are left out
        assert np.all(lay.slack_cols[dropped]) and np.all(res.col[dropped] == 0.0)


@pytest.mark.parametrize("name", ["summer-sa-1200-midday", "summer-sa-1700-afternoon"])
def test_the_next_decision_without_free_rows_reaches_the_full_lp_optimum_from_the_carried_basis(name: str) -> None:
    """The warm path the option takes: the next decision's LPs, without their free rows, solved from the previous
    decision's basis shifted (restricted to the rows and columns HiGHS gets), reach the optimum of the full LP
    solved from scratch, and the basis read back for the decision after has the full LP's shape."""
    pb, warm = load_instance(name)
    solver = ScpSolver(pb)
    res = solver.solve(pb, warm)
    nxt, sd, it = next_decision_started(solver, pb, res)
    lay = solver.layout
    for kind, radius in (("polish", None), ("tr", 0.125)):
        x = solver.numbers(nxt, sd, it, radius)
        lp = lay.assemble(x)
        keep = ~_free(lp)
        hs = solver._new_highs()
        sol, keep_end, cols = solver._solve_lp(hs, lp, keep, x, lay.shift_basis(*res.lp_points[kind]))
        assert sol.ok
        assert sol.objective == pytest.approx(lp_optimum(solver, lp), rel=1e-9, abs=1e-9)
        col_status, row_status = solver._full_status(hs, lp, keep_end, cols, sol.col, sol.row_value)
        assert col_status.shape == (lay.n_cols,) and row_status.shape == (lay.n_rows,)
        assert np.all(row_status[~keep_end] == 1)          # a left-out free row is basic (its slack)
        # that basis is a valid start of the full LP: it reaches the same optimum
        assert lp_optimum(solver, lp, (col_status, row_status)) == pytest.approx(sol.objective, rel=1e-9, abs=1e-9)


def _rows_given(solver: ScpSolver, pb: MpcProblem, warm, previous_lp) -> list[int]:  # noqa: ANN001
    """The number of rows HiGHS got for each LP of one solve, and the solve's result."""
    seen: list[int] = []
    original = solver._solve_lp

    def spy(hs, lp, row_keep, *args, **kwargs):  # noqa: ANN001, ANN202 - records the rows of each LP
        out = original(hs, lp, row_keep, *args, **kwargs)
        seen.append(int(hs.getNumRow()))
        return out

    solver._solve_lp = spy  # type: ignore[method-assign]
    try:
        solver.last = solver.solve(pb, warm, previous_lp)  # type: ignore[attr-defined]
    finally:
        del solver._solve_lp
    return seen


def test_free_rows_are_left_out_only_at_carried_decisions_where_the_fan_is_in_the_lp() -> None:
    summer, warm_s = load_instance("summer-sa-1200-midday")
    winter, warm_w = load_instance("winter-sa-0900-morning")
    ns, warm_n = load_instance("winter-ns-0900-morning")
    for pb, warm, fewer_by_default in ((summer, warm_s, True), (winter, warm_w, False), (ns, warm_n, False)):
        for mode, fewer in (("fan", fewer_by_default), ("off", False), ("all", True)):
            solver = ScpSolver(pb, ScpOptions(drop_free_rows=mode))
            n_rows = solver.layout.n_rows
            cold = _rows_given(solver, pb, warm, None)
            assert cold and set(cold) == {n_rows}          # a cold decision: every row (the recorded instances' path)
            first = solver.last                            # type: ignore[attr-defined]
            carried = _rows_given(solver, next_problem(pb, first), shift_plan(first.plan), first.lp_points)
            assert carried
            assert all(n < n_rows for n in carried) if fewer else set(carried) == {n_rows}
    assert ScpOptions().drop_free_rows == "fan"
    with pytest.raises(ValueError, match="drop_free_rows"):
        ScpSolver(summer, ScpOptions(drop_free_rows="spot"))


def test_a_cold_decision_keeps_the_best_of_its_extra_starts_and_counts_every_lp() -> None:
    """``cold_extra_starts``: a decision without a warm plan or previous bases is solved once more from each
    constant plan and the lowest true objective is kept, with the LPs of all solves counted; a warm decision
    is solved once."""
    pb, warm = load_instance("summer-sa-0700-before-arrival")
    starts = ((0.5, 30.0), (1.0, 16.0))
    plain = ScpSolver(pb).solve(pb, None)
    singles = [ScpSolver(pb).solve(pb, _constant(pb, v, u)) for v, u in starts]
    multi = ScpSolver(pb, ScpOptions(cold_extra_starts=starts)).solve(pb, None)
    best = min([plain, *singles], key=lambda r: r.evaluation.objective)
    assert multi.evaluation.objective == best.evaluation.objective
    assert multi.evaluation.objective <= plain.evaluation.objective
    assert multi.lp_solves == plain.lp_solves + sum(r.lp_solves for r in singles)
    assert multi.simplex_iterations == plain.simplex_iterations + sum(r.simplex_iterations for r in singles)
    warm_once = ScpSolver(pb, ScpOptions(cold_extra_starts=starts)).solve(pb, warm)
    assert warm_once.lp_solves == ScpSolver(pb).solve(pb, warm).lp_solves


def _constant(pb: MpcProblem, flow_m3_s: float, supply_c: float):  # noqa: ANN202 - a Plan
    from thermalsim.control.mpc.problem import Plan
    return Plan(np.full((len(pb.channel_rooms), pb.horizon), flow_m3_s), np.full(pb.horizon, supply_c),
                np.zeros((pb.n_rooms, pb.horizon)))
