"""HiGHS SCP against IPOPT on recorded instances (fast subset by default; all instances: slow)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from thermalsim.control.mpc.reference import IpoptReference, best_of_starts, standard_starts
from thermalsim.control.mpc.scp import ScpMpcSolver, ScpOptions

from conftest import INSTANCE_DIR, load_instance


def test_direct_and_pyomo_update_paths_agree(winter_midday) -> None:
    pb, warm = winter_midday
    a = ScpMpcSolver(pb, ScpOptions(update="direct")).solve(pb, warm)
    b = ScpMpcSolver(pb, ScpOptions(update="pyomo")).solve(pb, warm)
    assert a.evaluation.objective == pytest.approx(b.evaluation.objective, rel=1e-6)


def test_winter_midday_within_1pct_of_ipopt(winter_midday) -> None:
    pb, warm = winter_midday
    res = ScpMpcSolver(pb).solve(pb, warm)
    ref = IpoptReference(pb)
    starts = standard_starts(pb, warm)
    best = min(ref.solve(starts[k], k).evaluation.objective for k in ("cold", "warm-shifted"))
    assert res.evaluation.objective <= 1.01 * best
    assert res.evaluation.max_violation <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(INSTANCE_DIR.glob("*.json")), ids=lambda p: p.stem)
def test_all_instances_within_1pct_of_best_ipopt_start(path: Path) -> None:
    pb, warm = load_instance(path.stem)
    res = ScpMpcSolver(pb).solve(pb, warm)
    ipopt = best_of_starts(pb, warm)
    assert res.evaluation.max_violation <= max(1e-6, ipopt[0].evaluation.max_violation + 1e-6)
    assert res.evaluation.objective <= 1.01 * ipopt[0].evaluation.objective + 1e-3   # 1e-3 kWh: empty days (J ~ 0)
