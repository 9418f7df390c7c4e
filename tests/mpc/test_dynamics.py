"""The MPC's composed 10-min map equals the plant's twenty 30-s Euler steps (DESIGN.md §7.2)."""
from __future__ import annotations

import numpy as np
import pytest

from thermalsim.control.mpc.dynamics import RoomModelParams, interval_map
from thermalsim.control.mpc.problem import room_flows
from thermalsim.control.mpc.scp import ScpSolver
from thermalsim.physics import PAPER_PARAMS as P
from thermalsim.physics import RoomState, single_region_step, two_region_step

PRM = RoomModelParams(*[np.array([[x]]) for x in (P.rho_sigma_kj_m3_k, P.c_room_kj_k, P.c_oc_kj_k, P.alpha_ex_kw_k,
                                                  P.alpha_in_kw_k, P.q_ap_kw, P.q_oc_kw, P.q_he_kw)])


@pytest.mark.parametrize("seed", range(5))
def test_composed_map_equals_20_plant_steps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    v, u, tex, o, s = rng.uniform(0, 0.8), rng.uniform(12, 35), rng.uniform(-20, 32), float(rng.integers(0, 2)), rng.uniform()
    t0, d0 = rng.uniform(18, 28), rng.uniform(0, 2)
    st = RoomState(np.array([t0]), np.array([d0]), np.array([t0]))
    t_sr = np.array([t0])
    for _ in range(20):
        st = two_region_step(st, supply_temp_c=u, room_flow_m3_s=v, t_out_c=tex, occupied=o, heater_duty=s, tau_s=30.0, params=P)
        t_sr = single_region_step(t_sr, supply_temp_c=u, room_flow_m3_s=v, t_out_c=tex, occupied=o, tau_s=30.0, params=P)
    mp = interval_map(np.array([[v]]), tex, o, PRM, n_sub=20, tau_s=30.0)
    t = mp.phi * t0 + mp.psi * d0 + mp.g_u * u + mp.g_s * s + mp.c
    d = mp.b_n * d0 + mp.l_s * s + mp.l_c
    assert t.item() == pytest.approx(st.t_base_c.item(), abs=1e-10)      # exact up to round-off
    assert d.item() == pytest.approx(st.delta_k.item(), abs=1e-12)
    ms = interval_map(np.array([[v]]), tex, o, PRM, n_sub=20, tau_s=30.0, single_region=True)
    assert (ms.phi * t0 + ms.g_u * u + ms.c).item() == pytest.approx(t_sr.item(), abs=1e-10)
    # the v-derivative used by the SCP linearisation (central difference, step 1e-6 m^3/s)
    h = 1e-6
    f = lambda vv: (lambda m: m.phi * t0 + m.psi * d0 + m.g_u * u + m.g_s * s + m.c)(  # noqa: E731
        interval_map(np.array([[vv]]), tex, o, PRM, n_sub=20, tau_s=30.0)).item()
    fd = (f(v + h) - f(v - h)) / (2 * h)
    an = (mp.d_phi * t0 + mp.d_psi * d0 + mp.d_g_u * u + mp.d_g_s * s + mp.d_c).item()
    assert an == pytest.approx(fd, rel=1e-6, abs=1e-8)


def test_first_hour_of_plan_matches_plant(winter_midday) -> None:
    """Under perfect prediction the plan's first hour equals the plant within 0.01 K (brief: a few 0.01 K)."""
    pb, warm = winter_midday
    res = ScpSolver(pb).solve(pb, warm)
    plan, ev = res.plan, res.evaluation
    v = room_flows(pb, plan.flow_m3_s)
    st = RoomState(np.asarray(pb.t0_c), np.asarray(pb.delta0_k), np.asarray(pb.t0_c))
    occ = pb.occ()
    worst = 0.0
    for k in range(6):
        for _ in range(pb.n_sub):
            st = two_region_step(st, supply_temp_c=plan.supply_temp_c[k], room_flow_m3_s=v[:, k], t_out_c=pb.t_out_c[k],
                                 occupied=occ[:, k], heater_duty=plan.heater_duty[:, k], tau_s=pb.tau_s, params=P)
        worst = max(worst, float(np.max(np.abs(st.t_base_c - ev.t_c[:, k + 1]))),
                    float(np.max(np.abs(st.t_oc_c - (ev.t_c + ev.delta_k)[:, k + 1]))))
    assert worst < 0.01
