"""The MPC's 10-minute prediction model, composed exactly from the plant's 30-s Euler steps.

docs/mpc.md §1: the plant integrates the energy-conserving two-region ODEs (docs/physics.md)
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
from scipy.linalg.lapack import dgtsv as _dgtsv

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


def delta_map(occupied: ArrayLike, p: RoomModelParams, *, n_sub: int, tau_s: float,
              shape: tuple[int, ...] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flow-free 10-min map of the occupied-region offset: Delta_N = b_n Delta_0 + l_s S + l_c.

    b = 1 - tau alpha_in / C_oc per substep (paper Eq. 5 in the conserving form), so
    b_n = b^N, l_s = (1 - b^N)/(1 - b) tau Q_he / C_oc [K per unit duty] and
    l_c = (1 - b^N)/(1 - b) tau Q_oc O / C_oc [K]. Arrays broadcast to ``shape`` (default: that of
    ``occupied`` with the parameters). This is the only place the Delta recurrence is written.
    """
    o = np.asarray(occupied, dtype=float)
    shape = np.broadcast(o, p.c_oc).shape if shape is None else shape
    b = 1.0 - tau_s * p.alpha_in / p.c_oc
    b_n = b ** int(n_sub)
    geo_n = (1.0 - b_n) / (1.0 - b)
    l_s = geo_n * tau_s / p.c_oc * p.q_he
    l_c = geo_n * tau_s / p.c_oc * p.q_oc * o
    bc = lambda x: np.broadcast_to(x, shape).copy()  # noqa: E731 - local broadcasting helper
    return bc(b_n), bc(l_s), bc(l_c)


@dataclass(frozen=True)
class FlowFreeTerms:
    """The parts of ``interval_map`` that do not depend on the flow, for one decision's outdoor
    temperatures, occupancy and parameters (``flow_free_terms``): the substep weights, the
    flow-free drive and the Delta map. Read-only arrays, shapes as in ``interval_map``."""

    shape: tuple[int, ...]
    single_region: bool
    wts: np.ndarray                 # (..., N, 2) or (..., N, 6): weights of the substep sums
    da: np.ndarray                  # da/dv [per m^3/s]
    c_u: np.ndarray                 # tau rho sigma / C [K per (degC m^3/s)]
    e_lin: np.ndarray               # tau / C (alpha_ex T_ex + Q_air O) [K]
    kappa: np.ndarray | None        # tau alpha_in / C (two-region only)
    d_occ: np.ndarray | None
    d_per_s: np.ndarray | None
    b_n: np.ndarray | None
    l_s: np.ndarray | None
    l_c: np.ndarray | None


def _read_only(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


def flow_free_terms(t_out_c: ArrayLike, occupied: ArrayLike, p: RoomModelParams, *, n_sub: int, tau_s: float,
                    single_region: bool = False, shape: tuple[int, ...]) -> FlowFreeTerms:
    """The flow-free parts of ``interval_map`` at ``shape`` (that of its broadcast inputs): computed
    once per decision and reused by every iterate (the same arithmetic as ``interval_map`` without
    them, so the map is bit-for-bit the same)."""
    t_ex = np.asarray(t_out_c, dtype=float)
    o = np.asarray(occupied, dtype=float)
    n = int(n_sub)
    m = np.arange(n, dtype=float)                     # substep index 0..N-1
    da = np.broadcast_to(-tau_s * p.rho_sigma / p.c_room, shape)

    def lowered(w: np.ndarray) -> np.ndarray:         # weights of the derivative (interval_map docstring)
        out = np.zeros_like(w)
        out[..., :-1] = (m[1:] * w[..., 1:])
        return out
    ones = np.ones(n)
    q_air = p.q_ap + (p.q_oc if single_region else 0.0)
    e_lin = np.broadcast_to(tau_s / p.c_room * (p.alpha_ex * t_ex + q_air * o), shape)   # e without the v u part
    c_u = np.asarray(tau_s * p.rho_sigma / p.c_room)
    if single_region:
        wts = np.stack([ones, lowered(ones)], axis=-1)                 # (N, 2)
        _read_only(wts)
        return FlowFreeTerms(shape, True, wts, da, c_u, e_lin, None, None, None, None, None, None)
    b = np.broadcast_to(1.0 - tau_s * p.alpha_in / p.c_oc, shape)[..., :1, None]   # (..., 1, 1): flow-free
    bm = b ** m                                   # b^m, (..., 1, N)
    geo = (1.0 - bm) / (1.0 - b)                  # sum_{i<m} b^i
    # sums over m of a^(N-1-m) x_m = sums over i of a^i x_(N-1-i): reverse the v-free factor instead
    bm_rev, geo_rev = bm[..., 0, ::-1], geo[..., 0, ::-1]
    ones_b = np.broadcast_to(ones, bm_rev.shape)
    wts = np.stack([ones_b, bm_rev, geo_rev, lowered(ones_b), lowered(bm_rev), lowered(geo_rev)], axis=-1)  # (..., N, 6)
    kappa = np.broadcast_to(tau_s * p.alpha_in / p.c_room, shape)
    d_occ = np.broadcast_to(tau_s / p.c_oc * p.q_oc * o, shape)   # d without the heater part
    d_per_s = np.broadcast_to(tau_s / p.c_oc * p.q_he, shape)     # d per unit heater duty
    b_n, l_s, l_c = delta_map(o, p, n_sub=n, tau_s=tau_s, shape=shape)
    _read_only(wts, b_n, l_s, l_c)
    return FlowFreeTerms(shape, False, wts, da, c_u, e_lin, kappa, d_occ, d_per_s, b_n, l_s, l_c)


def interval_map(
    room_flow_m3_s: ArrayLike, t_out_c: ArrayLike, occupied: ArrayLike, p: RoomModelParams, *,
    n_sub: int, tau_s: float, single_region: bool = False, flow_free: FlowFreeTerms | None = None,
) -> IntervalMap:
    """Exact composition of ``n_sub`` forward-Euler steps of length ``tau_s`` [s] (module docstring).

    Parameters
    ----------
    room_flow_m3_s : flow into each room [m^3/s], shape (n_rooms, H) (or broadcastable)
    t_out_c : outdoor temperature per interval [degC], broadcastable to the flow
    occupied : predicted occupancy per room and interval [0/1]
    p : per-room parameters with arrays of shape (n_rooms, 1) so that they broadcast over H
    single_region : use paper Eq. 1 (no occupied region, no SPOT heater) instead of Eqs. 4-7
    flow_free : ``flow_free_terms`` of these outdoor temperatures, occupancy and parameters, if
        already computed (one decision's iterates share them); the result does not depend on it

    The sums over the substeps m = 0..N-1 are written with the powers a^0..a^(N-1), built by a
    cumulative product (one multiplication per power instead of a ``pow`` call). Every sum is a
    weighted sum of those powers whose weights do not depend on v (1, m, powers of b), so all six
    are one batched matrix product of the powers with a (N, 6) weight matrix per room. No closed
    form (1 - a^N)/(1 - a) is used: a and b may coincide for some flow.
    """
    v = np.asarray(room_flow_m3_s, dtype=float)
    n = int(n_sub)
    if flow_free is None:
        t_ex = np.asarray(t_out_c, dtype=float)
        o = np.asarray(occupied, dtype=float)
        shape = np.broadcast(v, t_ex, o, p.c_room).shape
        ff = flow_free_terms(t_ex, o, p, n_sub=n, tau_s=tau_s, single_region=single_region, shape=shape)
    else:
        ff = flow_free
        shape = ff.shape
        if ff.single_region != single_region or np.broadcast(v, np.empty(shape)).shape != shape:
            raise ValueError("interval_map: flow_free terms of another structure")
    a = np.broadcast_to(1.0 - tau_s * (p.rho_sigma * v + p.alpha_ex) / p.c_room, shape)
    da = ff.da
    pw = np.empty(shape + (n,))                       # a^m, m = 0..N-1
    pw[..., 0] = 1.0
    if n > 1:
        pw[..., 1:] = a[..., None]
        np.cumprod(pw[..., 1:], axis=-1, out=pw[..., 1:])
    sums = pw @ ff.wts
    if single_region:
        s_a, d_s_a = sums[..., 0], sums[..., 1] * da
    else:
        s_a, d_s_a = sums[..., 0], sums[..., 3] * da
    phi = pw[..., -1] * a
    d_phi = n * pw[..., -1] * da
    e_lin = ff.e_lin
    g_u = s_a * ff.c_u * v
    d_g_u = ff.c_u * (s_a + v * d_s_a)
    if single_region:
        zeros = np.zeros(shape)
        return IntervalMap(phi=phi, psi=zeros, g_u=np.broadcast_to(g_u, shape).copy(), g_s=zeros.copy(),
                           c=s_a * e_lin, d_phi=d_phi, d_psi=zeros.copy(), d_g_u=np.broadcast_to(d_g_u, shape).copy(),
                           d_g_s=zeros.copy(), d_c=d_s_a * e_lin, b_n=zeros.copy(), l_s=zeros.copy(), l_c=zeros.copy())
    kappa = ff.kappa
    assert kappa is not None and ff.d_occ is not None and ff.d_per_s is not None   # two-region terms
    assert ff.b_n is not None and ff.l_s is not None and ff.l_c is not None
    psi = kappa * sums[..., 1]
    d_psi = kappa * sums[..., 4] * da
    g_d = kappa * sums[..., 2]                        # multiplies d
    d_g_d = kappa * sums[..., 5] * da
    return IntervalMap(
        phi=phi, psi=psi, g_u=g_u, g_s=g_d * ff.d_per_s, c=s_a * e_lin + g_d * ff.d_occ,
        d_phi=d_phi, d_psi=d_psi, d_g_u=d_g_u, d_g_s=d_g_d * ff.d_per_s, d_c=d_s_a * e_lin + d_g_d * ff.d_occ,
        b_n=ff.b_n, l_s=ff.l_s, l_c=ff.l_c,
    )


def linear_recurrence(gain: np.ndarray, drive: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x_{k+1} = gain_k x_k + drive_k for each row, x_0 given: (n, H), (n, H), (n,) -> (n, H+1).

    Solved as one lower-bidiagonal system (LAPACK ``dgtsv``) for all rows at once. With a unit
    diagonal and |gain| < 1 no pivoting occurs, so every value is computed by exactly the
    arithmetic of the loop (drive_k + gain_k x_k), only without a Python loop over k. Falls back
    to the loop if a gain is >= 1 in magnitude (pivoting would change the arithmetic).
    """
    g = np.asarray(gain, dtype=float)
    r = np.asarray(drive, dtype=float)
    n_rows, h = g.shape
    out = np.empty((n_rows, h + 1))
    if n_rows == 0:
        return out
    if h == 0 or not np.all(np.abs(g) < 1.0):
        out[:, 0] = x0
        for k in range(h):
            out[:, k + 1] = g[:, k] * out[:, k] + r[:, k]
        return out
    sub = np.zeros((n_rows, h + 1))
    sub[:, 1:] = -g
    rhs = np.empty((n_rows, h + 1))
    rhs[:, 0] = x0
    rhs[:, 1:] = r
    size = n_rows * (h + 1)
    _, _, _, x, info = _dgtsv(sub.ravel()[1:], np.ones(size), np.zeros(size - 1), rhs.ravel())
    if info != 0:  # pragma: no cover - a unit-diagonal bidiagonal system is never singular
        raise RuntimeError(f"dgtsv failed (info {info})")
    return x.reshape(n_rows, h + 1)


def simulate(
    t0_c: np.ndarray, delta0_k: np.ndarray, room_flow_m3_s: np.ndarray, supply_temp_c: np.ndarray,
    heater_duty: np.ndarray, t_out_c: np.ndarray, occupied: np.ndarray, p: RoomModelParams, *,
    n_sub: int, tau_s: float, single_region: bool = False, interval: IntervalMap | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted grid-point states of a plan with the composed map.

    Parameters
    ----------
    t0_c, delta0_k : initial room temperature [degC] and occupied-region offset [K], (n_rooms,)
    room_flow_m3_s, heater_duty, occupied : (n_rooms, H)
    supply_temp_c, t_out_c : (H,)
    interval : the composed map at these flows, if already computed (``interval_map``)

    Returns
    -------
    T [degC] and Delta [K], each (n_rooms, H + 1), column 0 the initial state.
    """
    mp = interval if interval is not None else interval_map(
        room_flow_m3_s, t_out_c[None, :], occupied, p, n_sub=n_sub, tau_s=tau_s, single_region=single_region)
    s = np.asarray(heater_duty, dtype=float)
    u = np.asarray(supply_temp_c, dtype=float)
    d0 = np.zeros(len(t0_c)) if single_region else np.asarray(delta0_k, dtype=float)
    d = linear_recurrence(mp.b_n, mp.l_s * s + mp.l_c, d0)
    t = linear_recurrence(mp.phi, mp.psi * d[:, :-1] + mp.g_u * u[None, :] + mp.g_s * s + mp.c,
                          np.asarray(t0_c, dtype=float))
    return t, d
