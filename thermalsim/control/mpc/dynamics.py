"""The MPC's 10-minute prediction model, composed exactly from the plant's 30-s Euler steps.

DESIGN.md §7 pitfall 2: the plant integrates the energy-conserving two-region ODEs (docs/physics.md)
with forward Euler at tau = 30 s; an MPC that takes one 600-s Euler step instead over-predicts the
occupied-region rise. This module composes the N = 20 substeps of one decision interval exactly.

For one room with the inputs (v, u, T_ex, O, S) held over the interval, one substep is

    T+ = a T + e + kappa Delta,           a = 1 - tau (rho sigma v + alpha_ex) / C,  kappa = tau alpha_in / C
    Delta+ = b Delta + d,                 b = 1 - tau alpha_in / C_oc
    e = tau / C (rho sigma v u + alpha_ex T_ex + Q_ap O),   d = tau / C_oc (Q_oc O + Q_he S)

(paper Eqs. 4-5 in the conserving form of thermalsim.physics.thermal). Composing N substeps gives

    Delta_N = b^N Delta_0 + (1 - b^N)/(1 - b) d                                        (v-free, linear)
    T_N     = a^N T_0 + kappa sum_m a^(N-1-m) b^m Delta_0 + (sum_m a^m) e
              + kappa sum_m a^(N-1-m) (1 - b^m)/(1 - b) d                              (m = 0..N-1)

For fixed v the 10-min map is affine in (T_0, Delta_0, u, T_ex, O, S); its coefficients are
polynomials of degree N in v - the only nonlinearity of the prediction model. The single-region
model (paper Eq. 1) is the special case kappa = 0, Delta = 0 and Q_ap -> Q_ap + Q_oc.

All functions are vectorised: ``v`` and the parameter arrays broadcast (typically (n_rooms, H)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

PLANT_MODELS: tuple[str, ...] = ("two-region-conserving", "single-region")


@dataclass(frozen=True)
class RoomModelParams:
    """Per-room parameters of the prediction model, arrays of shape (n_rooms,).

    Units: rho_sigma [kJ/(m^3 K)], capacities [kJ/K], alphas [kW/K], loads [kW].
    """

    rho_sigma: np.ndarray
    c_room: np.ndarray
    c_oc: np.ndarray
    alpha_ex: np.ndarray
    alpha_in: np.ndarray
    q_ap: np.ndarray
    q_oc: np.ndarray
    q_he: np.ndarray


@dataclass(frozen=True)
class IntervalMap:
    """Coefficients of the composed 10-min map and their derivatives with respect to v.

    T_N = phi T_0 + psi Delta_0 + g_u u + g_s S + c ;   Delta_N = b_n Delta_0 + l_s S + l_c
    d_* are d(*)/dv [per m^3/s]. Shapes: those of the broadcast inputs.
    """

    phi: np.ndarray
    psi: np.ndarray
    g_u: np.ndarray
    g_s: np.ndarray
    c: np.ndarray
    d_phi: np.ndarray
    d_psi: np.ndarray
    d_g_u: np.ndarray
    d_g_s: np.ndarray
    d_c: np.ndarray
    b_n: np.ndarray
    l_s: np.ndarray
    l_c: np.ndarray


def interval_map(
    room_flow_m3_s: ArrayLike, t_out_c: ArrayLike, occupied: ArrayLike, p: RoomModelParams, *,
    n_sub: int, tau_s: float, single_region: bool = False,
) -> IntervalMap:
    """Exact composition of ``n_sub`` forward-Euler steps of length ``tau_s`` [s] (module docstring).

    Parameters
    ----------
    room_flow_m3_s : flow into each room [m^3/s], shape (n_rooms, H) (or broadcastable)
    t_out_c : outdoor temperature per interval [degC], broadcastable to the flow
    occupied : predicted occupancy per room and interval [0/1]
    p : per-room parameters with arrays of shape (n_rooms, 1) so that they broadcast over H
    single_region : use paper Eq. 1 (no occupied region, no SPOT heater) instead of Eqs. 4-7
    """
    v = np.asarray(room_flow_m3_s, dtype=float)
    t_ex = np.asarray(t_out_c, dtype=float)
    o = np.asarray(occupied, dtype=float)
    n = int(n_sub)
    m = np.arange(n, dtype=float)                     # substep index 0..N-1
    a = 1.0 - tau_s * (p.rho_sigma * v + p.alpha_ex) / p.c_room
    da = -tau_s * p.rho_sigma / p.c_room * np.ones_like(a)
    a_e = a[..., None]
    pw = a_e ** m                                     # a^m, m = 0..N-1
    pw_m1 = np.where(m > 0, a_e ** np.maximum(m - 1.0, 0.0), 0.0)   # a^(m-1) (0 for m = 0)
    s_a = pw.sum(-1)
    d_s_a = (m * pw_m1).sum(-1) * da
    phi = a ** n
    d_phi = n * a ** (n - 1) * da
    q_air = p.q_ap + (p.q_oc if single_region else 0.0)
    e_lin = tau_s / p.c_room * (p.alpha_ex * t_ex + q_air * o)          # e without the v u part
    g_u = s_a * tau_s * p.rho_sigma * v / p.c_room
    d_g_u = tau_s * p.rho_sigma / p.c_room * (s_a + v * d_s_a)
    shape = np.broadcast(a, t_ex, o).shape
    if single_region:
        zeros = np.zeros(shape)
        c = s_a * e_lin
        d_c = d_s_a * e_lin
        return IntervalMap(phi=np.broadcast_to(phi, shape).copy(), psi=zeros, g_u=np.broadcast_to(g_u, shape).copy(),
                           g_s=zeros.copy(), c=np.broadcast_to(c, shape).copy(),
                           d_phi=np.broadcast_to(d_phi, shape).copy(), d_psi=zeros.copy(),
                           d_g_u=np.broadcast_to(d_g_u, shape).copy(), d_g_s=zeros.copy(),
                           d_c=np.broadcast_to(d_c, shape).copy(), b_n=zeros.copy(), l_s=zeros.copy(),
                           l_c=zeros.copy())
    b = 1.0 - tau_s * p.alpha_in / p.c_oc
    kappa = tau_s * p.alpha_in / p.c_room
    b_e = np.asarray(b, dtype=float)[..., None]
    bm = b_e ** m                                     # b^m
    geo = (1.0 - bm) / (1.0 - b_e)                    # sum_{i<m} b^i
    rev = n - 1.0 - m                                 # exponent N-1-m
    a_rev = a_e ** rev
    a_rev_m1 = np.where(rev > 0, a_e ** np.maximum(rev - 1.0, 0.0), 0.0)
    k_e = np.asarray(kappa, dtype=float)[..., None]
    psi = (k_e * a_rev * bm).sum(-1)
    d_psi = (k_e * rev * a_rev_m1 * bm).sum(-1) * da
    g_d = (k_e * a_rev * geo).sum(-1)                 # multiplies d
    d_g_d = (k_e * rev * a_rev_m1 * geo).sum(-1) * da
    d_occ = tau_s / p.c_oc * p.q_oc * o               # d without the heater part
    d_per_s = tau_s / p.c_oc * p.q_he                 # d per unit heater duty
    c = s_a * e_lin + g_d * d_occ
    d_c = d_s_a * e_lin + d_g_d * d_occ
    b_n = np.asarray(b, dtype=float) ** n
    geo_n = (1.0 - b_n) / (1.0 - np.asarray(b, dtype=float))
    bc = lambda x: np.broadcast_to(x, shape).copy()  # noqa: E731 - local broadcasting helper
    return IntervalMap(
        phi=bc(phi), psi=bc(psi), g_u=bc(g_u), g_s=bc(g_d * d_per_s), c=bc(c),
        d_phi=bc(d_phi), d_psi=bc(d_psi), d_g_u=bc(d_g_u), d_g_s=bc(d_g_d * d_per_s), d_c=bc(d_c),
        b_n=bc(b_n), l_s=bc(geo_n * d_per_s), l_c=bc(geo_n * d_occ),
    )


def simulate(
    t0_c: np.ndarray, delta0_k: np.ndarray, room_flow_m3_s: np.ndarray, supply_temp_c: np.ndarray,
    heater_duty: np.ndarray, t_out_c: np.ndarray, occupied: np.ndarray, p: RoomModelParams, *,
    n_sub: int, tau_s: float, single_region: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted grid-point states of a plan with the composed map.

    Parameters
    ----------
    t0_c, delta0_k : initial room temperature [degC] and occupied-region offset [K], (n_rooms,)
    room_flow_m3_s, heater_duty, occupied : (n_rooms, H)
    supply_temp_c, t_out_c : (H,)

    Returns
    -------
    T [degC] and Delta [K], each (n_rooms, H + 1), column 0 the initial state.
    """
    mp = interval_map(room_flow_m3_s, t_out_c[None, :], occupied, p, n_sub=n_sub, tau_s=tau_s,
                      single_region=single_region)
    n_rooms, horizon = room_flow_m3_s.shape
    t = np.empty((n_rooms, horizon + 1))
    d = np.empty((n_rooms, horizon + 1))
    t[:, 0] = t0_c
    d[:, 0] = 0.0 if single_region else delta0_k
    u = np.asarray(supply_temp_c, dtype=float)
    for k in range(horizon):
        t[:, k + 1] = (mp.phi[:, k] * t[:, k] + mp.psi[:, k] * d[:, k] + mp.g_u[:, k] * u[k]
                       + mp.g_s[:, k] * heater_duty[:, k] + mp.c[:, k])
        d[:, k + 1] = mp.b_n[:, k] * d[:, k] + mp.l_s[:, k] * heater_duty[:, k] + mp.l_c[:, k]
    return t, d
