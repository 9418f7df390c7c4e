"""The LP assembled directly (lp.py) is the LP the declared Pyomo model gives (pyomo_model.py),
and its objective is the true-model objective of problem.evaluate at the iterate."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csc_matrix

from mpc_harness import load_instance
from thermalsim.control.mpc.lp import LpLayout
from thermalsim.control.mpc.problem import static_data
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
    pb, warm = load_instance(name)
    if mode:
        pb.occupant_heat_comfort = mode
    solver = ScpSolver(pb)
    sd = static_data(pb)
    it = solver._start(pb, sd, warm)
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
    pb, warm = load_instance(name)
    if mode:
        pb.occupant_heat_comfort = mode
    solver = ScpSolver(pb)
    sd = static_data(pb)
    it = solver._start(pb, sd, warm)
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
