"""HiGHS SCP against IPOPT on recorded instances.

* Default: every instance file (40) against the best-of-starts IPOPT objective recorded in
  ``ipopt_reference.json`` (written by ``make_ipopt_reference.py``, which
  runs ``reference.best_of_starts`` on every instance file).
* Slow (``-m slow``): every instance file (40; winter and summer, occupied and empty) against
  IPOPT run live from all standard starts (cold, warm-shifted, four constant plans).

Criterion (DESIGN.md §7 pitfall 4): J_HiGHS <= 1.01 x min over starts of J_IPOPT (+1e-3 kWh for
empty days with J ~ 0), and the HiGHS plan's constraint violation on the nonlinear model <= 1e-6
(or no worse than IPOPT's + 1e-6 where the instance's initial state already violates a limit).
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from thermalsim.control.mpc.reference import IpoptReference, best_of_starts, standard_starts
from thermalsim.control.mpc.scp import ScpMpcSolver, ScpOptions

from conftest import INSTANCE_DIR, load_instance

REFERENCE = json.loads((Path(__file__).parent / "ipopt_reference.json").read_text(encoding="utf-8"))


def _check(res, best_obj: float, best_viol: float) -> None:
    assert res.evaluation.max_violation <= max(1e-6, best_viol + 1e-6), res.evaluation.max_violation
    assert res.evaluation.objective <= 1.01 * best_obj + 1e-3, (res.evaluation.objective, best_obj)


def test_direct_and_pyomo_update_paths_agree(winter_midday) -> None:
    pb, warm = winter_midday
    a = ScpMpcSolver(pb, ScpOptions(update="direct")).solve(pb, warm)
    b = ScpMpcSolver(pb, ScpOptions(update="pyomo")).solve(pb, warm)
    assert a.evaluation.objective == pytest.approx(b.evaluation.objective, rel=1e-6)


def test_winter_midday_within_1pct_of_ipopt_live(winter_midday) -> None:
    pb, warm = winter_midday
    res = ScpMpcSolver(pb).solve(pb, warm)
    ref = IpoptReference(pb)
    best = ref.solve(standard_starts(pb, warm)["warm-shifted"], "warm-shifted").evaluation.objective
    assert res.evaluation.objective <= 1.01 * best
    assert res.evaluation.max_violation <= 1e-6


@pytest.mark.parametrize("name", sorted(p.stem for p in INSTANCE_DIR.glob("*.json")))
def test_every_instance_within_1pct_of_recorded_best_ipopt(name: str) -> None:
    pb, warm = load_instance(name)
    res = ScpMpcSolver(pb).solve(pb, warm)
    ref = REFERENCE[name]
    _check(res, ref["best_objective"], ref["best_violation"])


def test_reference_file_covers_at_least_20_instances() -> None:
    names = {p.stem for p in INSTANCE_DIR.glob("*.json")}
    assert len(set(REFERENCE) & names) >= 20


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(INSTANCE_DIR.glob("*.json")), ids=lambda p: p.stem)
def test_all_instances_within_1pct_of_best_ipopt_start(path: Path) -> None:
    pb, warm = load_instance(path.stem)
    res = ScpMpcSolver(pb).solve(pb, warm)
    ipopt = best_of_starts(pb, warm)
    _check(res, ipopt[0].evaluation.objective, ipopt[0].evaluation.max_violation)


def test_highs_time_limit_is_offset_by_the_cumulative_run_time(winter_midday) -> None:
    """HiGHS compares time_limit with the cumulative run time of the instance (ERGO-Code/HiGHS #1331):
    without the offset every solve after ~time_budget_s of total HiGHS time ended in kTimeLimit."""
    pb, warm = winter_midday
    s = ScpMpcSolver(pb, ScpOptions(time_budget_s=5.0))
    for _ in range(3):
        s.solve(pb, warm)
    _, limit = s.highs.getOptionValue("time_limit")
    assert limit >= s.highs.getRunTime() - 1e-9


def test_robust_lower_comfort_bound_excludes_occupant_and_heater_heat() -> None:
    pb, warm = load_instance("winter-sa-0900-morning")
    pb.occupant_heat_comfort = "robust"
    off = pb.occupant_offset_k()
    lo_nom = pb.comfort_bounds()[0]
    lo1 = pb.comfort_bounds_at(1)[0]
    occ = pb.occ() > 0
    assert off.min() >= 0.0 and off[:, 0].max() == 0.0
    assert (lo1[occ] >= lo_nom[occ]).all() and (lo1[occ] - lo_nom[occ]).max() > 0.3   # ~0.7 K steady offset
    res = ScpMpcSolver(pb).solve(pb, warm)
    ev = res.evaluation
    assert ev.max_violation <= 1e-6
    # the plan's T_oc without the horizon's heater part meets the raised lower bound (on the true model)
    ds = pb.heater_offset_k(res.plan.heater_duty)
    y = (ev.t_c + ev.delta_k - ds)[:, 1:]
    assert (y[occ] >= lo1[occ] - 1e-6).all()
