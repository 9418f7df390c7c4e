"""One MPC optimisation instance: data, JSON save/load and evaluation on the true nonlinear model.

An ``MpcProblem`` holds everything needed to rebuild one receding-horizon problem (building
parameters, comfort bands, initial state, forecasts, the supply-temperature hold, options), so
that the HiGHS scheme (``scp.py``), IPOPT (``reference.py``) and do-mpc (benchmarks) solve the
*same* problem from a file. ``evaluate`` is the single definition of objective and constraint
violation used by all of them (docs/mpc.md, "Formulation").

Objective [kWh over the horizon] (paper Eq. 2, with SPOT heater Eq. 8, energy Eq. 10):

    J = sum_k dt_h [ rho sigma V_k (u_k - T_cu,k)/eta_h + rho sigma V_k (T_mx,k - T_cu,k)/eta_c
                     + k_f V_k^2 + sum_j Q_he,j S_jk ]
        + M_c * (sum of comfort slacks [K]) + M_l * (sum of room-limit slacks [K])

    T_mx,k = r_k T_ret,k + (1 - r_k) T_ex,k,   T_cu,k = min(u_k, T_mx,k),
    T_ret,k = mean_j (T_jk + T_j,k+1) / 2   (mean room temperature over the interval, trapezoid)

Comfort (Eq. 11 at the interval's two grid points, for every predicted-occupied interval k):
    T_low,j + margin <= T_oc,j,p - w_jk / P1 <= T_high,j - margin,  p in {k, k+1}
where w = P2 v_a - P3 v_a^2 in [0, P2^2/(4 P3)] is the SPOT fan's PMV reduction.
Room limits: 18 <= T_j,p, T_oc,j,p <= 28 at every p = 1..H.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermalsim.control.mpc.dynamics import (FlowFreeTerms, IntervalMap, RoomModelParams, delta_map, flow_free_terms,
                                             linear_recurrence, simulate)
from thermalsim.physics.comfort import FAN_MAX_EFFECT_PMV, P1

SCHEMA_VERSION = 1
ROOM_PARAM_FIELDS = ("rho_sigma", "c_room", "c_oc", "alpha_ex", "alpha_in", "q_ap", "q_oc", "q_he")


@dataclass
class MpcProblem:
    """One receding-horizon MPC instance (units in field names; arrays as lists in JSON).

    Flow decisions are per *channel*: an equal-split zone is one channel whose flow is split
    equally between its rooms (paper Eq. 1's 1/n_r); a per-room-damper zone has one channel per
    room. ``channel_rooms[c]`` lists the rooms of channel c; ``zone_channels[z]`` the channels of
    zone z.
    """

    name: str
    season: str
    room_params: dict[str, list[float]]          # ROOM_PARAM_FIELDS -> (n_rooms,)
    ahu_rho_sigma: float                         # [kJ/(m^3 K)]
    eta_heating: float
    eta_cooling: float
    k_fan_kw_s2_m6: float
    channel_rooms: list[list[int]]
    zone_channels: list[list[int]]
    zone_min_flow_occupied_m3_s: list[float]
    zone_max_flow_m3_s: list[float]
    t_low_c: list[float]                         # comfort band per room (still air)
    t_high_c: list[float]
    t0_c: list[float]                            # initial integrated room temperature
    delta0_k: list[float]                        # initial occupied-region offset
    t_out_c: list[float]                         # (H,) outdoor forecast per interval
    occupancy: list[list[int]]                   # (n_rooms, H) predicted occupancy 0/1
    u_phase_steps: int = 0                       # steps since the last on-the-hour point (0 = on the hour)
    u_period_steps: int = 6                      # u may change every this many steps (1 h)
    u_hold_c: float | None = None                # u of the previous decision when not on the hour
    supply_temp_min_c: float = 12.0
    supply_temp_max_c: float = 35.0
    recirc_min: float = 0.0
    recirc_max: float = 0.8
    room_temp_min_c: float = 18.0
    room_temp_max_c: float = 28.0
    n_sub: int = 20                              # plant substeps per interval
    tau_s: float = 30.0                          # plant step [s]
    single_region: bool = False
    heater_available: bool = False               # SPOT heater (SA, winter by default)
    fan_available: bool = False                  # SPOT fan (SA, summer by default)
    spot_only_occupied: bool = True              # SPOT may act only at predicted-occupied steps
    comfort_margin_k: float = 0.0
    occupant_heat_comfort: str = "nominal"       # "nominal" | "robust" (lower comfort bound without Q_oc O)
    penalty_comfort_kwh_per_k: float = 100.0
    penalty_limits_kwh_per_k: float = 1000.0
    meta: dict[str, Any] = field(default_factory=dict)

    # ----- derived arrays --------------------------------------------------------------
    @property
    def n_rooms(self) -> int:
        return len(self.t0_c)

    @property
    def horizon(self) -> int:
        return len(self.t_out_c)

    @property
    def n_channels(self) -> int:
        return len(self.channel_rooms)

    @property
    def dt_h(self) -> float:
        """Interval length [h]."""
        return self.n_sub * self.tau_s / 3600.0

    def params(self, shape_h: bool = True) -> RoomModelParams:
        """Per-room model parameters, arrays (n_rooms, 1) if ``shape_h`` else (n_rooms,)."""
        arr = {k: np.asarray(self.room_params[k], dtype=float) for k in ROOM_PARAM_FIELDS}
        if shape_h:
            arr = {k: v[:, None] for k, v in arr.items()}
        return RoomModelParams(**arr)

    def room_channel(self) -> np.ndarray:
        """Channel of each room, (n_rooms,)."""
        out = np.empty(self.n_rooms, dtype=int)
        for c, rooms in enumerate(self.channel_rooms):
            out[rooms] = c
        return out

    def room_share(self) -> np.ndarray:
        """Fraction of its channel's flow each room receives, (n_rooms,)."""
        out = np.empty(self.n_rooms)
        for rooms in self.channel_rooms:
            out[rooms] = 1.0 / len(rooms)
        return out

    def occ(self) -> np.ndarray:
        return np.asarray(self.occupancy, dtype=float).reshape(self.n_rooms, self.horizon)

    def new_block(self) -> np.ndarray:
        """(H,) True where u may change at the start of step k (k >= 1); k = 0 see ``u_hold_c``."""
        k = np.arange(self.horizon)
        nb = (self.u_phase_steps + k) % self.u_period_steps == 0
        nb[0] = self.u_hold_c is None
        return nb

    def zone_occupied(self, occ: np.ndarray | None = None) -> np.ndarray:
        """(n_zones, H) 1 if any room of the zone is predicted occupied (``occ``: ``self.occ()`` if formed)."""
        occ = self.occ() if occ is None else occ
        out = np.zeros((len(self.zone_channels), self.horizon))
        for z, chans in enumerate(self.zone_channels):
            rooms = [r for c in chans for r in self.channel_rooms[c]]
            out[z] = occ[rooms].max(axis=0)
        return out

    def channel_bounds(self, zocc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(n_channels, H) lower/upper flow bounds of each channel [m^3/s] (``zocc``: ``zone_occupied()``
        if formed).

        A single-channel zone carries the zone's occupied minimum on its channel; zones with
        several channels get it as a row constraint (``zone_rows``)."""
        lo = np.zeros((self.n_channels, self.horizon))
        hi = np.zeros((self.n_channels, self.horizon))
        zocc = self.zone_occupied() if zocc is None else zocc
        for z, chans in enumerate(self.zone_channels):
            for c in chans:
                hi[c] = self.zone_max_flow_m3_s[z]
                if len(chans) == 1:
                    lo[c] = self.zone_min_flow_occupied_m3_s[z] * zocc[z]
        return lo, hi

    def spot_bounds(self, occ: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(n_rooms, H) upper bounds of heater duty [-] and fan effect w [PMV]."""
        occ = self.occ() if occ is None else occ
        allowed = occ if self.spot_only_occupied else np.ones((self.n_rooms, self.horizon))
        s_ub = allowed * (1.0 if (self.heater_available and not self.single_region) else 0.0)
        w_ub = allowed * (FAN_MAX_EFFECT_PMV if self.fan_available else 0.0)
        return s_ub, w_ub

    def comfort_bounds(self, occ: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(n_rooms, H) band on T_oc - w/P1 for interval k (both grid points); +-inf if unoccupied."""
        occ = (self.occ() if occ is None else occ) > 0
        lo = np.asarray(self.t_low_c, dtype=float)[:, None] + self.comfort_margin_k
        hi = np.asarray(self.t_high_c, dtype=float)[:, None] - self.comfort_margin_k
        return (np.where(occ, lo, -np.inf) * np.ones((1, self.horizon)),
                np.where(occ, hi, np.inf) * np.ones((1, self.horizon)))

    def occupant_offset_k(self) -> np.ndarray:
        """(n_rooms, H+1) part of the occupied-region offset Delta caused by the PREDICTED occupant heat.

        Delta's map is flow-free (dynamics.py), so this part, Delta^occ_{k+1} = b^N Delta^occ_k + l_c,k
        with Delta^occ_0 = 0, does not depend on any decision. Zero for the single-region model."""
        b_n, _, l_c = self._delta_map()
        return self._delta_response(b_n, l_c, 0.0)

    def heater_offset_k(self, heater_duty: np.ndarray) -> np.ndarray:
        """(n_rooms, H+1) part of Delta caused by the planned SPOT heater duty of the horizon (linear in S;
        Delta^S_{k+1} = b^N Delta^S_k + l_s S_k, Delta^S_0 = 0). Used by the robust lower comfort bound."""
        b_n, l_s, _ = self._delta_map()
        return self._delta_response(b_n, l_s * np.asarray(heater_duty, float), 0.0)

    def delta_free_k(self) -> np.ndarray:
        """(n_rooms, H+1) Delta without any heater: from the measured Delta_0, with the predicted occupant
        heat (Delta^0_{k+1} = b^N Delta^0_k + l_c,k). Delta = Delta^0 + heater_offset_k(S) for any plan.
        Zero for the single-region model."""
        b_n, _, l_c = self._delta_map()
        return self._delta_response(b_n, l_c, np.asarray(self.delta0_k, float))

    def _delta_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return delta_map(self.occ(), self.params(), n_sub=self.n_sub, tau_s=self.tau_s,
                         shape=(self.n_rooms, self.horizon))

    def _delta_response(self, b_n: np.ndarray, drive: np.ndarray, x0: np.ndarray | float) -> np.ndarray:
        """(n_rooms, H+1) flow-free Delta recurrence D_{k+1} = b^N D_k + drive_k from D_0 = x0."""
        if self.single_region:
            return np.zeros((self.n_rooms, self.horizon + 1))
        return linear_recurrence(b_n, np.broadcast_to(drive, b_n.shape), np.broadcast_to(x0, (self.n_rooms,)))

    def comfort_bounds_at(self, e: int) -> tuple[np.ndarray, np.ndarray]:
        """(n_rooms, H) band on T_oc - w/P1 at grid point p = k + e (e in {0, 1}) of interval k.

        With ``occupant_heat_comfort = "robust"`` the LOWER bound is raised by the predicted
        occupant-heat part of Delta at that grid point: the lower bound then holds for the offset
        without any occupant heat in the horizon (the worst case the "occupied if any 30-s sample"
        forecast allows: an occupant who has just arrived). The upper bound keeps the nominal model,
        which counts the occupant heat over the whole interval (its worst case). In robust mode the
        lower bound also applies to T_oc WITHOUT the horizon's planned heater part ``heater_offset_k``
        (the SPOT heater runs only while someone is present, so it has not acted yet either); the
        solvers and ``evaluate`` subtract that part on the lower rows."""
        lo, hi = self.comfort_bounds()
        if self.occupant_heat_comfort == "robust":
            lo = lo + self.occupant_offset_k()[:, e:self.horizon + e]
        return lo, hi

    def validate(self) -> None:
        """Raise ValueError naming the field if shapes or values are inconsistent."""
        n, h = self.n_rooms, self.horizon
        for k in ROOM_PARAM_FIELDS:
            if len(self.room_params.get(k, [])) != n:
                raise ValueError(f"room_params.{k} must have {n} entries")
        for name in ("t_low_c", "t_high_c", "delta0_k"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} must have {n} entries")
        if np.asarray(self.occupancy).shape != (n, h):
            raise ValueError(f"occupancy must be {n} x {h}, got {np.asarray(self.occupancy).shape}")
        rooms = sorted(r for c in self.channel_rooms for r in c)
        if rooms != list(range(n)):
            raise ValueError("channel_rooms must partition the rooms 0..n-1")
        if sorted(c for z in self.zone_channels for c in z) != list(range(self.n_channels)):
            raise ValueError("zone_channels must partition the channels")
        if h < 1:
            raise ValueError("the horizon needs at least one step")
        if self.occupant_heat_comfort not in ("nominal", "robust"):
            raise ValueError(f"occupant_heat_comfort must be 'nominal' or 'robust', got {self.occupant_heat_comfort!r}")

    # ----- JSON -------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["schema_version"] = SCHEMA_VERSION
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "MpcProblem":
        d = dict(d)
        ver = d.pop("schema_version", SCHEMA_VERSION)
        if ver != SCHEMA_VERSION:
            raise ValueError(f"MPC instance schema_version {ver} not supported (expected {SCHEMA_VERSION})")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown MPC instance field(s) {unknown}")
        p = cls(**d)
        p.validate()
        return p

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1), encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> "MpcProblem":
        return cls.from_json(json.loads(Path(path).read_text(encoding="utf-8")))


@dataclass(frozen=True)
class Plan:
    """Controls over the horizon: channel flows (n_channels, H) [m^3/s], u (H,) [degC],
    heater duty (n_rooms, H) [-]; optionally r (H,) [-] and fan effect w (n_rooms, H) [PMV]
    (None = the best value for the given flows, temperatures and states, in closed form)."""

    flow_m3_s: np.ndarray
    supply_temp_c: np.ndarray
    heater_duty: np.ndarray
    recirc: np.ndarray | None = None
    fan_effect_pmv: np.ndarray | None = None


@dataclass(frozen=True)
class Evaluation:
    """A plan evaluated on the true model (composed 30-s dynamics, Eq. 2/8 power)."""

    objective: float              # energy + penalties [kWh]
    energy_kwh: float
    comfort_slack_sum_k: float
    comfort_slack_max_k: float
    limit_slack_max_k: float
    bound_violation: float        # max violation of u/r/flow/hold/SPOT bounds (0 if admissible)
    t_c: np.ndarray               # (n_rooms, H+1) room temperature
    delta_k: np.ndarray           # (n_rooms, H+1)
    recirc: np.ndarray            # (H,)
    fan_effect_pmv: np.ndarray    # (n_rooms, H)
    power_kw: np.ndarray          # (H,)
    mixed_air_c: np.ndarray | None = None   # (H,) T_mx for the plan's r (the best r when the plan has none)

    @property
    def max_violation(self) -> float:
        """Largest violation of any constraint on the nonlinear model [K or native units]."""
        return max(self.comfort_slack_max_k, self.limit_slack_max_k, self.bound_violation)


def room_flows(problem: MpcProblem, flow_m3_s: np.ndarray) -> np.ndarray:
    """(n_rooms, H) flow into each room from the channel flows."""
    return np.asarray(flow_m3_s)[problem.room_channel()] * problem.room_share()[:, None]


def coil_power_kw(problem: MpcProblem, total_flow: np.ndarray, u: np.ndarray, t_mx: np.ndarray) -> np.ndarray:
    """Heating + cooling coil power with T_cu = min(u, T_mx), Eq. 2 [kW]."""
    g = problem.ahu_rho_sigma * total_flow
    return g * (np.maximum(u - t_mx, 0.0) / problem.eta_heating + np.maximum(t_mx - u, 0.0) / problem.eta_cooling)


def best_mixing(problem: MpcProblem, u: np.ndarray, t_ret: np.ndarray, t_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Recirculation r in [r_min, r_max] minimising the coil power for each interval, and T_mx.

    r enters only the power (the supply air is at u whatever r), so the best r is the one whose
    T_mx = T_ex + r (T_ret - T_ex) is closest to u (exact, closed form)."""
    span = t_ret - t_out
    m_a = t_out + problem.recirc_min * span
    m_b = t_out + problem.recirc_max * span
    lo, hi = np.minimum(m_a, m_b), np.maximum(m_a, m_b)
    t_mx = np.clip(u, lo, hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(np.abs(span) > 1e-12, (t_mx - t_out) / span, problem.recirc_max)
    return np.clip(r, problem.recirc_min, problem.recirc_max), t_mx


@dataclass(frozen=True)
class StaticData:
    """The decision-independent arrays of one problem, computed once per solve (``static_data``).

    Shapes: (n_rooms, H) unless stated; comfort bounds on T_oc - w/P1 at grid point k + e of
    interval k (+-inf where the interval is predicted unoccupied); ``delta_free_k`` (n_rooms, H+1)."""

    occ: np.ndarray
    t_out_c: np.ndarray              # (H,)
    params: RoomModelParams
    room_channel: np.ndarray         # (n_rooms,)
    room_share: np.ndarray           # (n_rooms,)
    flow_lo: np.ndarray              # (n_channels, H)
    flow_hi: np.ndarray
    heater_ub: np.ndarray
    fan_ub: np.ndarray
    comfort_lo: tuple[np.ndarray, np.ndarray]   # e = 0, 1
    comfort_hi: np.ndarray
    new_block: np.ndarray            # (H,)
    zone_occupied: np.ndarray        # (n_zones, H)
    delta_free_k: np.ndarray         # (n_rooms, H+1) Delta without heater (measured Delta_0 + occupant heat)
    q_he_kw: np.ndarray              # (n_rooms,)
    flow_free: FlowFreeTerms | None = None   # the flow-free parts of the composed map (dynamics.interval_map)


def static_data(problem: MpcProblem) -> StaticData:
    """Everything ``evaluate`` and the solvers need that no decision changes.

    The ``MpcProblem`` methods' own arithmetic (``channel_bounds``, ``spot_bounds``,
    ``comfort_bounds_at``, ``delta_free_k`` ...), with the occupancy array, the parameters and the
    flow-free Delta map formed once and passed to them (called on their own, they form them once
    per call: 9 times per decision)."""
    occ = problem.occ()
    params = problem.params()
    n, h = problem.n_rooms, problem.horizon
    zocc = problem.zone_occupied(occ)
    c_lo, c_hi = problem.channel_bounds(zocc)
    s_ub, w_ub = problem.spot_bounds(occ)
    lo, hi = problem.comfort_bounds(occ)
    b_n, _, l_c = delta_map(occ, params, n_sub=problem.n_sub, tau_s=problem.tau_s, shape=(n, h))
    if problem.occupant_heat_comfort == "robust":
        offset = problem._delta_response(b_n, l_c, 0.0)           # occupant_offset_k
        lo0, lo1 = lo + offset[:, 0:h], lo + offset[:, 1:h + 1]
    else:
        lo0, lo1 = lo, lo
    t_out = np.asarray(problem.t_out_c, dtype=float)
    return StaticData(
        occ=occ, t_out_c=t_out, params=params,
        room_channel=problem.room_channel(), room_share=problem.room_share(), flow_lo=c_lo, flow_hi=c_hi,
        heater_ub=s_ub, fan_ub=w_ub, comfort_lo=(lo0, lo1), comfort_hi=hi, new_block=problem.new_block(),
        zone_occupied=zocc, delta_free_k=problem._delta_response(b_n, l_c, np.asarray(problem.delta0_k, float)),
        q_he_kw=np.asarray(problem.room_params["q_he"], dtype=float),
        flow_free=flow_free_terms(t_out[None, :], occ, params, n_sub=problem.n_sub, tau_s=problem.tau_s,
                                  single_region=problem.single_region, shape=(n, h)),
    )


def evaluate(problem: MpcProblem, plan: Plan, *, static: StaticData | None = None,
             interval: IntervalMap | None = None, states: tuple[np.ndarray, np.ndarray] | None = None) -> Evaluation:
    """Objective and constraint violations of ``plan`` on the true nonlinear model.

    ``static`` (``static_data(problem)``), ``interval`` (the composed map at the plan's room
    flows) and ``states`` (T, Delta of the plan from ``simulate``) may be passed in when already
    computed; the result does not depend on it."""
    sd = static if static is not None else static_data(problem)
    n, h = problem.n_rooms, problem.horizon
    f = np.asarray(plan.flow_m3_s, dtype=float)
    u = np.asarray(plan.supply_temp_c, dtype=float)
    s = np.asarray(plan.heater_duty, dtype=float)
    t_out = sd.t_out_c
    if states is None:
        v_room = f[sd.room_channel] * sd.room_share[:, None]
        t, d = simulate(np.asarray(problem.t0_c, float), np.asarray(problem.delta0_k, float), v_room, u, s, t_out,
                        sd.occ, sd.params, n_sub=problem.n_sub, tau_s=problem.tau_s,
                        single_region=problem.single_region, interval=interval)
    else:
        t, d = states
    t_ret = 0.5 * (t[:, :-1] + t[:, 1:]).mean(axis=0)
    if plan.recirc is None:
        r, t_mx = best_mixing(problem, u, t_ret, t_out)
    else:
        r = np.asarray(plan.recirc, dtype=float)
        t_mx = r * t_ret + (1.0 - r) * t_out
    total = f.sum(axis=0)
    power = coil_power_kw(problem, total, u, t_mx) + problem.k_fan_kw_s2_m6 * total ** 2 + (sd.q_he_kw[:, None] * s).sum(0)
    energy = float(power.sum() * problem.dt_h)
    t_oc = t + d
    hi = sd.comfort_hi
    w_ub = sd.fan_ub
    if plan.fan_effect_pmv is None:
        need = np.maximum(t_oc[:, :-1], t_oc[:, 1:]) - hi          # K above the upper bound
        w = np.clip(P1 * np.where(np.isfinite(need), need, 0.0), 0.0, w_ub)
    else:
        w = np.asarray(plan.fan_effect_pmv, dtype=float)
    robust = problem.occupant_heat_comfort == "robust"
    ds = problem.heater_offset_k(s) if (robust and np.any(s != 0.0)) else None
    cs_sum, cs_max = 0.0, 0.0
    w_k = w / P1
    with np.errstate(invalid="ignore"):
        for e in (0, 1):
            y = t_oc[:, e:h + e] - w_k
            y_lo = y if ds is None else y - ds[:, e:h + e]
            low = np.maximum(sd.comfort_lo[e] - y_lo, 0.0)
            high = np.maximum(y - hi, 0.0)
            for viol in (low, high):
                # a violation is >= 0 or NaN (np.maximum propagates NaN); NaN and +inf count 0
                viol = np.where(viol < np.inf, viol, 0.0)
                cs_sum += float(viol.sum())
                cs_max = max(cs_max, float(viol.max()) if viol.size else 0.0)
    lim = np.maximum.reduce([problem.room_temp_min_c - t[:, 1:], t[:, 1:] - problem.room_temp_max_c,
                             problem.room_temp_min_c - t_oc[:, 1:], t_oc[:, 1:] - problem.room_temp_max_c,
                             np.zeros((n, h))])
    # bounds of the controls
    bv = [np.max(sd.flow_lo - f), np.max(f - sd.flow_hi), np.max(problem.supply_temp_min_c - u),
          np.max(u - problem.supply_temp_max_c), np.max(problem.recirc_min - r), np.max(r - problem.recirc_max)]
    bv += [np.max(-s), np.max(s - sd.heater_ub), np.max(-w), np.max(w - w_ub)]
    hold = np.abs(np.diff(u))[~sd.new_block[1:]]
    bv.append(float(hold.max()) if hold.size else 0.0)
    if problem.u_hold_c is not None:
        bv.append(abs(u[0] - problem.u_hold_c))
    for z, chans in enumerate(problem.zone_channels):
        if len(chans) > 1:
            zf = f[chans].sum(0)
            bv.append(np.max(problem.zone_min_flow_occupied_m3_s[z] * sd.zone_occupied[z] - zf))
            bv.append(np.max(zf - problem.zone_max_flow_m3_s[z]))
    penalty = problem.penalty_comfort_kwh_per_k * cs_sum + problem.penalty_limits_kwh_per_k * float(lim.sum())
    return Evaluation(
        objective=energy + penalty, energy_kwh=energy, comfort_slack_sum_k=cs_sum,
        comfort_slack_max_k=cs_max, limit_slack_max_k=float(lim.max()),
        bound_violation=max(0.0, float(max(bv))), t_c=t, delta_k=d, recirc=r, fan_effect_pmv=w, power_kw=power,
        mixed_air_c=t_mx,
    )
