"""The shifted start basis made structurally sound before HiGHS sees it (``LpLayout.repair_basis``,
docs/mpc.md §3 "Warm starts"): hand cases for each rule, and a real decision followed by the next
one, whose LP solved from the repaired shifted basis reaches the optimum of the LP solved from
scratch, with one basic variable per row and no fixed column basic."""
from __future__ import annotations


import numpy as np
import pytest

from mpc_harness import load_instance, lp_optimum, next_decision_started, started_solver
from thermalsim.control.mpc.controller import shift_plan
from thermalsim.control.mpc.lp import LpLayout
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver


def _lp_of(name: str, mode: str | None, radius: float | None = 0.125):
    pb, solver, sd, it = started_solver(name, mode)
    return pb, solver, solver.layout.assemble(solver.numbers(pb, sd, it, radius))


def _n_basic(col: np.ndarray, row: np.ndarray) -> int:
    return int(np.count_nonzero(col == 1) + np.count_nonzero(row == 1))


def test_fixed_columns_become_nonbasic() -> None:
    """A basic status on the held supply temperature u_0 (fixed: u_lo = u_hi) is removed; the hold
    row it leaves without a basic column becomes basic, so the count stays one per row."""
    pb, solver, lp = _lp_of("winter-ns-1200-midday", None)
    lay = solver.layout
    u0 = lay.cols["u"][0]
    lp.col_lower[u0] = lp.col_upper[u0] = 21.0         # held, as at a decision that is not on the hour
    col = np.zeros(lay.n_cols, dtype=np.int64)         # the slack basis with u_0 basic in place of hold row 0
    row = np.ones(lay.n_rows, dtype=np.int64)
    col[u0] = 1
    row[lay.rows["hold"][0]] = 0
    c, r = lay.repair_basis(lp, col, row)
    assert c[u0] == 0 and r[lay.rows["hold"][0]] == 1
    assert _n_basic(c, r) == lay.n_rows


def test_missing_basic_variables_are_the_latest_inequality_rows() -> None:
    """The last grid point's states basic in place of their dynamics rows (right count), then one
    comfort row at that grid point nonbasic: one basic variable is missing, and the repair makes the
    latest nonbasic inequality row basic, which is that row."""
    pb, solver, lp = _lp_of("winter-ns-1200-midday", None)
    lay = solver.layout
    col = np.zeros(lay.n_cols, dtype=np.int64)
    row = np.ones(lay.n_rows, dtype=np.int64)
    col[lay.cols["T"][:, -1]] = 1
    row[lay.rows["dynT"][:, -1]] = 0
    row[lay.rows["cHi"][2, -1]] = 0
    row[lay.rows["cHi"][2, 7]] = 0                     # an earlier nonbasic one (with a basic state in it), not chosen
    col[lay.cols["T"][2, 7]] = 1
    c, r = lay.repair_basis(lp, col, row)
    assert _n_basic(c, r) == lay.n_rows
    assert r[lay.rows["cHi"][2, -1]] == 1 and r[lay.rows["cHi"][2, 7]] == 0
    assert np.all(r[lay.rows["dynT"][:, -1]] == 0)     # equality rows are never the ones made basic


def test_an_empty_nonbasic_row_becomes_basic_and_a_spanned_basic_column_nonbasic() -> None:
    """Grid point 0's comfort row has only the fixed initial state (and its slacks): nonbasic with
    them nonbasic it is an empty row of the basis matrix. A basic slack whose only row has a basic
    slack itself lies in that slack's span."""
    pb, solver, lp = _lp_of("winter-ns-1200-midday", None)
    lay = solver.layout
    col = np.zeros(lay.n_cols, dtype=np.int64)
    row = np.ones(lay.n_rows, dtype=np.int64)
    r0 = lay.rows["cLo"][0, 0]
    row[r0] = 0                                        # nonbasic, no basic column in it: empty
    s = lay.cols["scl"][1, 5]                          # basic, its only row (cLo[1, 5]) has its slack basic
    col[s] = 1
    row[lay.rows["cHi"][1, 5]] = 0                     # keep the count right
    c, r = lay.repair_basis(lp, col, row)
    assert r[r0] == 1
    assert c[s] == 0
    assert _n_basic(c, r) == lay.n_rows


def test_a_surplus_of_basic_variables_is_removed_at_the_horizon_end() -> None:
    pb, solver, lp = _lp_of("summer-sa-1200-midday", None)
    lay = solver.layout
    col = np.zeros(lay.n_cols, dtype=np.int64)
    row = np.ones(lay.n_rows, dtype=np.int64)
    v_last = lay.cols["V"][0, -1]
    row[lay.rows["dynT"][:, -1]] = 0                   # the last step's states basic, its rows not: right count
    col[lay.cols["T"][:, -1]] = 1
    col[v_last] = 1                                    # one basic variable too many
    c, r = lay.repair_basis(lp, col, row)
    assert _n_basic(c, r) == lay.n_rows
    assert c[v_last] == 0                              # the latest basic column with a finite bound




@pytest.mark.parametrize("name,mode", [("winter-sa-0900-morning", "robust"), ("winter-sa-1700-afternoon", "robust"),
                                       ("winter-ns-1200-midday", None), ("summer-sa-1200-midday", None)])
def test_the_next_decision_solves_from_the_repaired_shifted_basis_to_the_lp_optimum(name: str, mode: str | None) -> None:
    pb, warm = load_instance(name)
    if mode:
        pb.occupant_heat_comfort = mode
    solver = ScpSolver(pb, ScpOptions(repair_basis="always"))
    res = solver.solve(pb, warm)
    nxt, sd, it = next_decision_started(solver, pb, res)
    lay = solver.layout
    for kind, radius in (("polish", None), ("tr", 0.125)):
        if kind not in res.lp_points:
            continue
        lp = lay.assemble(solver.numbers(nxt, sd, it, radius))
        col, row = lay.repair_basis(lp, *lay.shift_basis(*res.lp_points[kind]))
        assert _n_basic(col, row) == lay.n_rows
        assert not np.any((col == 1) & (lp.col_lower == lp.col_upper))
        values = [lp_optimum(solver, lp, start) for start in ((col, row), None)]
        assert values[0] == pytest.approx(values[1], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("name", ["winter-sa-0900-morning", "winter-sa-1700-afternoon"])
def test_the_first_trust_region_lp_reaches_the_same_optimum_by_either_simplex(name: str) -> None:
    """``carried_tr_simplex``: a decision's first trust-region LP, from the repaired shifted basis, solved
    by HiGHS's choice of simplex (simplex_strategy 0: primal from a primal-feasible start) and by the
    dual simplex reaches the optimum of the same LP solved from scratch (docs/mpc.md §5.7)."""
    pb, warm = load_instance(name)
    pb.occupant_heat_comfort = "robust"
    solver = ScpSolver(pb)
    res = solver.solve(pb, warm)
    nxt, sd, it = next_decision_started(solver, pb, res)
    lay = solver.layout
    lp = lay.assemble(solver.numbers(nxt, sd, it, 0.125))
    start = lay.repair_basis(lp, *lay.shift_basis(*res.lp_points["tr"]))
    values = {(strategy, basis is None): lp_optimum(solver, lp, basis, strategy)
              for strategy, basis in ((0, start), (1, start), (1, None))}
    scratch = values[(1, True)]
    assert values[(0, False)] == pytest.approx(scratch, rel=1e-9, abs=1e-9)
    assert values[(1, False)] == pytest.approx(scratch, rel=1e-9, abs=1e-9)


def test_the_carried_trust_region_lp_uses_highs_choice_only_where_the_bases_are_repaired() -> None:
    """Default ``carried_tr_simplex = "auto"``: HiGHS's choice for the first trust-region LP where the shifted
    bases are repaired (the SPOT heater in the LP), the dual simplex elsewhere and for every later LP (the
    trust-region instance is left on the dual simplex after each solve); a bad value is refused."""
    sa, warm = load_instance("winter-sa-0900-morning")
    ns, _ = load_instance("winter-ns-1200-midday")
    assert ScpSolver(sa).choose_carried_tr and not ScpSolver(ns).choose_carried_tr
    assert not ScpSolver(sa, ScpOptions(carried_tr_simplex="dual")).choose_carried_tr
    assert ScpSolver(ns, ScpOptions(carried_tr_simplex="choose")).choose_carried_tr
    assert not ScpSolver(sa, ScpOptions(repair_basis="off")).choose_carried_tr
    solver = ScpSolver(sa)
    seen: list[int] = []
    original = solver._solve_lp

    def spy(hs, *args, **kwargs):  # noqa: ANN001, ANN202 - records the strategy each LP is solved with
        if hs is solver.highs_by_kind["tr"]:
            seen.append(int(hs.getOptionValue("simplex_strategy")[1]))
        return original(hs, *args, **kwargs)

    solver._solve_lp = spy  # type: ignore[method-assign]
    first = solver.solve(sa, warm)
    assert seen and set(seen) == {1}                       # no carried basis: the dual simplex throughout
    seen.clear()
    solver.solve(sa, shift_plan(first.plan), first.lp_points)
    assert seen[0] == 0 and set(seen[1:]) <= {1}
    assert int(solver.highs_by_kind["tr"].getOptionValue("simplex_strategy")[1]) == 1
    with pytest.raises(ValueError, match="carried_tr_simplex"):
        ScpSolver(sa, ScpOptions(carried_tr_simplex="primal"))


def _first_lp_kind(solver: ScpSolver, pb, warm, previous_lp) -> str:  # noqa: ANN001
    solver.trace = []
    solver.solve(pb, warm, previous_lp)
    kinds = [e[1] for e in solver.trace if isinstance(e[0], int)]
    solver.trace = None
    return kinds[0]


def test_the_start_polish_is_left_out_only_where_a_decision_starts_from_repaired_carried_bases() -> None:
    """Default ``start_polish = "auto"`` (docs/mpc.md §5.8): a winter decision, or one with repaired bases (the
    SPOT heater in the LP), started from the previous decision's bases begins with the trust-region LP; a cold
    start (no previous decision: every recorded instance) and a summer decision without repaired bases keep the
    start polish; "always" keeps it everywhere, "carried" leaves it out wherever bases are carried; a bad value
    is refused."""
    sa, warm = load_instance("winter-sa-0900-morning")
    sa.occupant_heat_comfort = "robust"
    ns, ns_warm = load_instance("winter-ns-1200-midday")
    summer, summer_warm = load_instance("summer-ns-1200-midday")
    for pb, start, options, cold, carried in ((sa, warm, ScpOptions(), "polish", "tr"),
                                              (sa, warm, ScpOptions(start_polish="always"), "polish", "polish"),
                                              (ns, ns_warm, ScpOptions(), "polish", "tr"),
                                              (summer, summer_warm, ScpOptions(), "polish", "polish"),
                                              (summer, summer_warm, ScpOptions(start_polish="carried"), "polish", "tr")):
        solver = ScpSolver(pb, options)
        first = solver.solve(pb, start)
        assert _first_lp_kind(solver, pb, start, None) == cold
        assert _first_lp_kind(solver, pb, shift_plan(first.plan), first.lp_points) == carried
    with pytest.raises(ValueError, match="start_polish"):
        ScpSolver(sa, ScpOptions(start_polish="never"))
