"""The LP assembled directly (lp.py) is the LP the declared Pyomo model gives (pyomo_model.py),
and its objective is the true-model objective of problem.evaluate at the iterate."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csc_matrix

from mpc_harness import load_instance, started_solver
from thermalsim.control.mpc.lp import LpLayout
from thermalsim.control.mpc.pyomo_model import PyomoLp
from thermalsim.control.mpc.scp import ScpSolver, primal_point

#: one instance per LP structure: NS (merged comfort and limit rows), SA summer (fan: per-interval
#: comfort rows), SA winter with the heater in nominal comfort mode (separate limit rows), robust heater
CASES = [("winter-ns-1200-midday", None), ("summer-sa-1200-midday", None), ("winter-sa-0900-morning", None),
         ("winter-sa-0900-morning", "robust")]


def _matrix(lp, lay) -> csc_matrix:
    a = csc_matrix((lp.a_value, lp.a_index, lp.a_start), shape=(lay.n_rows, lay.n_cols)).copy()
    a.data[np.abs(a.data) < 1e-9] = 0.0          # HiGHS drops |a_ij| < 1e-9 (small_matrix_value) on both paths
    a.eliminate_zeros()
    return a


@pytest.mark.parametrize("name,mode", CASES)
def test_direct_assembly_equals_the_declared_pyomo_lp(name: str, mode: str | None) -> None:
    pb, solver, sd, it = started_solver(name, mode)
    pyomo = PyomoLp(pb, solver.layout)
    for radius in (None, 0.125):                      # the fixed-flow LP and a trust-region LP
        x = solver.numbers(pb, sd, it, radius)
        a, b = solver.layout.assemble(x), pyomo.lp_arrays(x)
        diff = abs(_matrix(a, solver.layout) - _matrix(b, solver.layout))
        assert diff.nnz == 0 or diff.max() <= 1e-12
        for field in ("col_cost", "col_lower", "col_upper", "row_lower", "row_upper"):
            np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=1e-12, err_msg=field)
        assert a.offset == pytest.approx(b.offset, abs=1e-12)


@pytest.mark.parametrize("name,mode", CASES)
def test_lp_objective_at_the_iterate_is_the_true_objective(name: str, mode: str | None) -> None:
    """At V = V̄ the LP is exact: its objective at the iterate's own point (states, coil power, slacks at
    the violations) is problem.evaluate's merit, so merged rows and their slack weights count exactly
    what the per-interval, per-limit penalties count."""
    pb, solver, sd, it = started_solver(name, mode)
    x = solver.numbers(pb, sd, it, None)
    lp = solver.layout.assemble(x)
    col, act = primal_point(solver.layout, it, x, lp, sd.delta_free_k)
    assert float(lp.col_cost @ col + lp.offset) == pytest.approx(it.merit, rel=1e-9, abs=1e-9)
    feas = np.maximum(lp.row_lower - act, 0.0).max(), np.maximum(act - lp.row_upper, 0.0).max()
    assert max(feas) <= 1e-7                           # the iterate is a feasible point of its LP


def test_basis_shift_moves_every_block_one_step_in_time() -> None:
    pb, _ = load_instance("summer-sa-1200-midday")
    lay = LpLayout.for_problem(pb)
    t = np.zeros(lay.n_cols)
    t[lay.cols["T"]] = np.arange(pb.horizon + 1)[None, :]
    t[lay.cols["u"]] = np.arange(pb.horizon)
    rows = np.zeros(lay.n_rows)
    rows[lay.rows["dynT"]] = np.arange(pb.horizon)[None, :]
    rows[lay.rows["cLo"]] = np.arange(pb.horizon)[None, :, None]
    c, r = lay.shift_point(t, rows)
    assert np.array_equal(c[lay.cols["T"]][0], np.r_[np.arange(1, pb.horizon + 1), pb.horizon])
    assert np.array_equal(c[lay.cols["u"]], np.r_[np.arange(1, pb.horizon), pb.horizon - 1])
    assert np.array_equal(r[lay.rows["dynT"]][2], np.r_[np.arange(1, pb.horizon), pb.horizon - 1])
    assert np.array_equal(r[lay.rows["cLo"]][1, :, 1], np.r_[np.arange(1, pb.horizon), pb.horizon - 1])


def _full_lp_optimum(solver: ScpSolver, lp) -> float:
    """The full LP solved from scratch the robust way (presolve and scaling on), for reference."""
    import highspy
    hs = highspy.Highs()
    hs.setOptionValue("output_flag", False)
    hs.passModel(solver.layout.n_cols, solver.layout.n_rows, int(lp.a_index.size), 1, 1, lp.offset, lp.col_cost,
                 lp.col_lower, lp.col_upper, lp.row_lower, lp.row_upper, lp.a_start, lp.a_index, lp.a_value,
                 solver._continuous)
    hs.run()
    assert hs.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return hs.getInfo().objective_function_value


@pytest.mark.parametrize("name,margin", [("winter-ns-1200-midday", 3.0), ("summer-sa-1200-midday", 3.0),
                                         ("winter-sa-0900-morning", 3.0), ("summer-sa-0000-midnight", 0.01),
                                         ("winter-sa-1700-afternoon", 0.01)])
def test_rows_by_need_give_the_full_lp_optimum(name: str, margin: float) -> None:
    """HiGHS gets only the comfort and limit rows within ``margin`` of a bound at the linearisation
    point; the result is the optimum of the full LP, also when the solution violates a row that was
    left out (margin 0.01 K: the rows it crosses are added and the LP solved again)."""
    from thermalsim.control.mpc.scp import ScpOptions, structural_point
    pb, solver, sd, it = started_solver(name, options=ScpOptions(lp_row_margin_k=margin))
    lay = solver.layout
    regrown = 0
    for radius in (None, 0.125, 0.5):
        x = solver.numbers(pb, sd, it, radius)
        lp = lay.assemble(x)
        keep = solver._near_rows(lp, lay.activity(lp, structural_point(lay, it, x, sd.delta_free_k)))
        assert 0 < keep.sum() < lay.n_rows                 # some rows really are left out
        res, keep_end, _ = solver._solve_lp(solver._new_highs(), lp, keep, x, None)
        assert res.ok
        regrown += int(keep_end.sum() > keep.sum())
        assert res.objective == pytest.approx(_full_lp_optimum(solver, lp), rel=1e-9, abs=1e-9)
        act = lay.activity(lp, res.col)                    # the full LP's rows hold at the solution
        assert max(np.max(lp.row_lower - act), np.max(act - lp.row_upper)) <= 1e-7
        assert np.array_equal(res.row_value, act) and res.row_dual.shape == (lay.n_rows,)
        assert np.all(res.row_dual[~keep_end] == 0.0)
    if margin < 0.1:
        assert regrown > 0                                 # the re-add path ran


def test_carried_basis_keeps_the_fixed_initial_state_nonbasic() -> None:
    """Shifted one step, a basis gives grid point 0 the old grid point 1's status (basic); the initial
    state is fixed, so its column is nonbasic in the carried basis (one basic variable per room and
    state block more would leave HiGHS a nearly singular start)."""
    pb, _ = load_instance("winter-sa-0900-morning")
    pb.occupant_heat_comfort = "robust"
    lay = LpLayout.for_problem(pb)
    assert lay.heater
    col = np.zeros(lay.n_cols, dtype=np.int64)
    row = np.zeros(lay.n_rows, dtype=np.int64)
    for name in ("T", "H"):
        col[lay.cols[name][:, 1:]] = 1                 # the states after the fixed first grid point basic
    c, r = lay.shift_basis(col, row)
    for name in ("T", "H"):
        assert np.all(c[lay.cols[name][:, 0]] == 0) and np.all(c[lay.cols[name][:, 1:]] == 1)
    assert np.count_nonzero(c == 1) == np.count_nonzero(col == 1)   # as many basic states as before
    # everything else is the plain shift
    plain, _ = lay.shift_point(col, row)
    other = np.ones(lay.n_cols, dtype=bool)
    other[lay.cols["T"][:, 0]] = other[lay.cols["H"][:, 0]] = False
    assert np.array_equal(c[other], plain[other])
