"""The fifth round's speed-ups are exact: static data and the flow-free parts of the composed map
formed once per decision give the same numbers, bit for bit, as the definitions they replace
(docs/mpc.md §5.6); the start-basis option keeps its meaning."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from thermalsim.control.mpc.controller import shift_plan
from thermalsim.control.mpc.dynamics import flow_free_terms, interval_map
from thermalsim.control.mpc.problem import static_data
from thermalsim.control.mpc.scp import ScpOptions, ScpSolver

from mpc_harness import INSTANCE_DIR, load_instance

INSTANCES = sorted(p.stem for p in INSTANCE_DIR.glob("*.json"))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("comfort", ["nominal", "robust"])
def test_static_data_equals_the_problem_methods_bit_for_bit(comfort: str) -> None:
    for name in INSTANCES:
        pb, _ = load_instance(name)
        pb = dataclasses.replace(pb, occupant_heat_comfort=comfort, comfort_margin_k=0.05 if comfort == "robust" else 0.0)
        sd = static_data(pb)
        c_lo, c_hi = pb.channel_bounds()
        s_ub, w_ub = pb.spot_bounds()
        (lo0, hi0), (lo1, _) = pb.comfort_bounds_at(0), pb.comfort_bounds_at(1)
        pairs = [(sd.flow_lo, c_lo), (sd.flow_hi, c_hi), (sd.heater_ub, s_ub), (sd.fan_ub, w_ub), (sd.comfort_lo[0], lo0),
                 (sd.comfort_lo[1], lo1), (sd.comfort_hi, hi0), (sd.zone_occupied, pb.zone_occupied()),
                 (sd.delta_free_k, pb.delta_free_k()), (sd.occ, pb.occ())]
        assert all(_same(a, b) for a, b in pairs), name
        if comfort == "robust":       # the robust lower bound really moved (the test compares something)
            assert not _same(lo0, pb.comfort_bounds()[0]) or not np.any(pb.occ())


@pytest.mark.parametrize("single_region", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_interval_map_with_precomputed_flow_free_terms_is_the_same_map(single_region: bool, seed: int) -> None:
    pb, _ = load_instance("winter-sa-1200-midday" if not single_region else "summer-ns-1200-midday")
    pb = dataclasses.replace(pb, single_region=single_region)
    sd = static_data(pb)
    n, h = pb.n_rooms, pb.horizon
    rng = np.random.default_rng(seed)
    v_room = rng.uniform(0.0, 0.8, (n, h)) * (rng.uniform(size=(n, h)) > 0.2)     # with exact zeros
    kw = dict(n_sub=pb.n_sub, tau_s=pb.tau_s, single_region=single_region)
    ff = flow_free_terms(sd.t_out_c[None, :], sd.occ, sd.params, shape=(n, h), **kw)
    plain = interval_map(v_room, sd.t_out_c[None, :], sd.occ, sd.params, **kw)
    fast = interval_map(v_room, sd.t_out_c[None, :], sd.occ, sd.params, flow_free=ff, **kw)
    for f in dataclasses.fields(plain):
        assert _same(getattr(plain, f.name), getattr(fast, f.name)), f.name
    with pytest.raises(ValueError, match="another structure"):
        interval_map(v_room, sd.t_out_c[None, :], sd.occ, sd.params, flow_free=ff, n_sub=pb.n_sub, tau_s=pb.tau_s,
                     single_region=not single_region)
    assert not ff.wts.flags.writeable                 # shared between iterates: nobody may write into it


def test_alien_start_basis_option_only_changes_how_a_consistent_basis_reaches_highs() -> None:
    """A decision solved from the previous decision's shifted, repaired bases (SA in winter: one basic
    variable per row by construction): with the option true every such basis is passed as alien, with
    false none is, and both reach a plan of the same quality."""
    pb, warm = load_instance("winter-sa-0900-morning")
    out = {}
    for alien in (True, False):
        solver = ScpSolver(pb, ScpOptions(alien_start_basis=alien))
        first = solver.solve(pb, warm)
        before = solver.alien_bases
        second = solver.solve(pb, shift_plan(first.plan), first.lp_points)
        out[alien] = (second, solver.alien_bases - before)
        assert second.status == "ok"
    assert out[True][1] >= 1 and out[False][1] == 0
    j_alien, j_plain = out[True][0].evaluation.objective, out[False][0].evaluation.objective
    assert abs(j_plain - j_alien) <= 5e-3 * abs(j_alien)


def test_only_the_repaired_start_bases_reach_highs_as_they_are_by_default() -> None:
    """Default ``alien_start_basis = "unrepaired"``: a decision started from the previous decision's bases passes
    the shifted bases that ``repair_basis`` made one-basic-variable-per-row (SA in winter) to HiGHS as they are,
    and every other start basis (SA in summer: shifted, not repaired) as alien; a bad value is refused."""
    counts = {}
    for name in ("winter-sa-0900-morning", "summer-sa-1200-midday"):
        pb, warm = load_instance(name)
        solver = ScpSolver(pb)
        assert solver.opt.alien_start_basis == "unrepaired"
        first = solver.solve(pb, warm)
        seen: list[bool] = []
        original = solver._basis

        def spy(col, row, repaired=False, _seen=seen, _orig=original):  # noqa: ANN001, ANN202 - records each basis
            b = _orig(col, row, repaired)
            _seen.append(bool(b.alien))
            return b

        solver._basis = spy  # type: ignore[method-assign]
        second = solver.solve(pb, shift_plan(first.plan), first.lp_points)
        assert second.status == "ok" and seen
        counts[name] = (solver.repairs_basis, seen)
    repaired, seen = counts["winter-sa-0900-morning"]
    assert repaired and not any(seen)              # the carried, repaired bases: not alien
    repaired, seen = counts["summer-sa-1200-midday"]
    assert not repaired and all(seen)              # shifted but not repaired: alien, as before
    pb, _ = load_instance("winter-sa-0900-morning")
    with pytest.raises(ValueError, match="alien_start_basis"):
        ScpSolver(pb, ScpOptions(alien_start_basis="never"))
