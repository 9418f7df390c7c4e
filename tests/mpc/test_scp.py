"""The SCP solver against IPOPT on recorded instances, its limits, and the previous solver.

* Default: every instance file (40) against the best-of-starts IPOPT objective recorded in
  ``ipopt_reference.json`` (benchmarks/mpc_harness/make_ipopt_reference.py runs
  ``reference.best_of_starts`` on every instance file).
* Slow (``-m slow``): every instance file against IPOPT run live from all standard starts.

Criterion (docs/mpc.md §4, the problem is nonconvex): J_HiGHS <= 1.01 x min over starts of
J_IPOPT (+1e-3 kWh for empty days with J ~ 0), and the plan's constraint violation on the
nonlinear model <= 1e-6 (or no worse than IPOPT's + 1e-6 where the instance's initial state
already violates a limit).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mpc_harness import INSTANCE_DIR, load_instance
from mpc_harness.reference import IpoptReference, best_of_starts, standard_starts
from thermalsim.control.mpc.scp import GUARD_STATUS, ScpOptions, ScpSolver
from thermalsim.control.mpc.scp_legacy import ScpMpcSolver, ScpOptions as LegacyOptions

REFERENCE = json.loads((Path(__file__).parent / "ipopt_reference.json").read_text(encoding="utf-8"))
NAMES = sorted(p.stem for p in INSTANCE_DIR.glob("*.json"))


def _check(res, best_obj: float, best_viol: float) -> None:
    assert res.evaluation.max_violation <= max(1e-6, best_viol + 1e-6), res.evaluation.max_violation
    assert res.evaluation.objective <= 1.01 * best_obj + 1e-3, (res.evaluation.objective, best_obj)


@pytest.fixture(scope="module")
def solvers():
    """One solver per problem structure, shared by the instance tests (as in a run)."""
    cache: dict = {}

    def get(pb):
        for s in cache.values():
            if s.matches(pb):
                return s
        cache[len(cache)] = ScpSolver(pb)
        return cache[len(cache) - 1]
    return get


@pytest.mark.parametrize("name", NAMES)
def test_every_instance_within_1pct_of_recorded_best_ipopt(name: str, solvers) -> None:
    pb, warm = load_instance(name)
    res = solvers(pb).solve(pb, warm)
    assert res.status in ("ok", "max-iter"), res.status
    ref = REFERENCE[name]
    _check(res, ref["best_objective"], ref["best_violation"])


def test_reference_file_covers_every_instance() -> None:
    assert set(NAMES) <= set(REFERENCE) and len(NAMES) == 40


def test_winter_midday_within_1pct_of_ipopt_live(winter_midday) -> None:
    pb, warm = winter_midday
    res = ScpSolver(pb).solve(pb, warm)
    best = IpoptReference(pb).solve(standard_starts(pb, warm)["warm-shifted"], "warm-shifted").evaluation.objective
    assert res.evaluation.objective <= 1.01 * best
    assert res.evaluation.max_violation <= 1e-6


def test_new_and_previous_solver_reach_the_same_optimum(winter_midday) -> None:
    pb, warm = winter_midday
    new = ScpSolver(pb).solve(pb, warm)
    old = ScpMpcSolver(pb).solve(pb, warm)
    assert new.evaluation.objective == pytest.approx(old.evaluation.objective, rel=1e-4)


def test_numpy_and_pyomo_assembly_give_the_same_solution(winter_midday) -> None:
    pb, warm = winter_midday
    a = ScpSolver(pb, ScpOptions(assembly="numpy")).solve(pb, warm)
    b = ScpSolver(pb, ScpOptions(assembly="pyomo")).solve(pb, warm)
    assert a.evaluation.objective == pytest.approx(b.evaluation.objective, rel=1e-9)
    assert a.lp_solves == b.lp_solves


def test_limits_count_lps_not_seconds() -> None:
    """The LP limit stops the scheme deterministically, with a valid (evaluated) plan."""
    pb, warm = load_instance("summer-ns-1200-midday")
    s = ScpSolver(pb, ScpOptions(max_lps=3))
    a, b = s.solve(pb, warm), s.solve(pb, warm)
    assert a.status == "lp-limit" and a.lp_solves == 3
    assert a.evaluation.objective == b.evaluation.objective                  # same counts, same result
    assert np.array_equal(a.plan.flow_m3_s, b.plan.flow_m3_s)
    assert a.evaluation.bound_violation <= 1e-9
    full = s.solve(pb, warm)
    assert full.evaluation.objective == a.evaluation.objective or full.lp_solves > 3


def test_the_wall_clock_guard_is_reported_when_it_fires(winter_midday) -> None:
    pb, warm = winter_midday
    res = ScpSolver(pb, ScpOptions(time_budget_s=0.0)).solve(pb, warm)
    assert res.status == GUARD_STATUS and res.lp_solves == 0
    assert res.evaluation.bound_violation <= 1e-9            # the warm start, projected: still a valid plan


def test_previous_solver_direct_and_pyomo_update_paths_agree(winter_midday) -> None:
    pb, warm = winter_midday
    a = ScpMpcSolver(pb, LegacyOptions(update="direct")).solve(pb, warm)
    b = ScpMpcSolver(pb, LegacyOptions(update="pyomo")).solve(pb, warm)
    assert a.evaluation.objective == pytest.approx(b.evaluation.objective, rel=1e-6)


def test_previous_solver_highs_time_limit_is_offset_by_the_cumulative_run_time(winter_midday) -> None:
    """HiGHS compares time_limit with the cumulative run time of the instance (ERGO-Code/HiGHS #1331)."""
    pb, warm = winter_midday
    s = ScpMpcSolver(pb, LegacyOptions(time_budget_s=5.0))
    for _ in range(3):
        s.solve(pb, warm)
    _, limit = s.highs.getOptionValue("time_limit")
    assert limit >= s.highs.getRunTime() - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_all_instances_within_1pct_of_best_ipopt_start(name: str) -> None:
    pb, warm = load_instance(name)
    res = ScpSolver(pb).solve(pb, warm)
    ipopt = best_of_starts(pb, warm)
    _check(res, ipopt[0].evaluation.objective, ipopt[0].evaluation.max_violation)


def test_robust_lower_comfort_bound_excludes_occupant_and_heater_heat() -> None:
    pb, warm = load_instance("winter-sa-0900-morning")
    pb.occupant_heat_comfort = "robust"
    off = pb.occupant_offset_k()
    lo_nom = pb.comfort_bounds()[0]
    lo1 = pb.comfort_bounds_at(1)[0]
    occ = pb.occ() > 0
    assert off.min() >= 0.0 and off[:, 0].max() == 0.0
    assert (lo1[occ] >= lo_nom[occ]).all() and (lo1[occ] - lo_nom[occ]).max() > 0.3   # ~0.7 K steady offset
    res = ScpSolver(pb).solve(pb, warm)
    ev = res.evaluation
    assert ev.max_violation <= 1e-6
    # the plan's T_oc without the horizon's heater part meets the raised lower bound (on the true model)
    ds = pb.heater_offset_k(res.plan.heater_duty)
    y = (ev.t_c + ev.delta_k - ds)[:, 1:]
    assert (y[occ] >= lo1[occ] - 1e-6).all()
