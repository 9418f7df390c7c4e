"""Grey-box room models fitted by the calibration: the plant's Eq. 1 (and Eqs. 4-7) with a
measured heating input.

Single region (Eq. 1 in [1], the plant's ``single_region_step``)::

    C dT/dt = H + alpha_ex (T_ex - T) + Q O
    H       = g x(t)             (exogenous proxy: water-delta-t, power)
            | g (u(t) - T)       (drive-temperature: Eq. 1's rho sigma v (u - T), g = rho sigma v)
            + a_sol I(t)         (optional solar extension)

Q = Q_oc + Q_ap (only the sum is identifiable: both multiply O), O = 1 when no occupancy
column is mapped. Two regions (the plant's energy-conserving two-region form, Eqs. 4-7 as
ODEs, see thermalsim.physics.thermal)::

    C    dT_un/dt  = H + alpha_ex (T_ex - T_un) + Q_ap O + alpha_in Delta
    C_oc dDelta/dt = Q_oc O - alpha_in Delta,      T_oc = T_un + Delta

How the heat H reaches the plant's step function: Eq. 1's heating/cooling term
rho sigma v (u - T) is passed an *equivalent supply* v = 1/(rho sigma) m^3/s (so that
rho sigma v = 1 kW/K) and u = T + H / (1 kW/K); then rho sigma v (u - T) = H exactly at every
step. Everything else (C, alpha_ex, the loads, forward Euler at the plant tick) is the
plant's own code.

Two simulators, tested to agree to round-off:

* :func:`simulate_plant` calls ``single_region_step`` / ``two_region_step`` at the plant tick
  ``plant_tau_s`` (30 s) for every tick - the reference;
* :func:`simulate` is the fast variant used by the optimiser: inputs are held over each
  sample (zero-order hold), so the n = step/plant_tau_s Euler steps of the linear
  equations compose exactly into x+ = A^n x + (sum_j A^j) tau b (the same composition
  of the plant's 30-s steps as the MPC's model, docs/mpc.md), evaluated for all days at once.

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal, Mapping

import numpy as np

from thermalsim.calibrate.data import CalibrationData
from thermalsim.physics.params import PAPER_PARAMS, PhysicalParams
from thermalsim.physics.thermal import RoomState, single_region_step, two_region_step

Region = Literal["single", "two"]
Sensor = Literal["t_un", "t_oc"]


@dataclass(frozen=True)
class ParamSpec:
    """One fitted parameter: name, unit, box bounds, initial value, meaning."""

    name: str
    unit: str
    lower: float
    upper: float
    initial: float
    description: str


#: Default bounds and initial values. C's lower bound is raised further by ModelSpec so that
#: every admissible parameter vector is Euler-stable and monotone at the plant tick.
DEFAULT_BOUNDS: dict[str, tuple[float, float, float]] = {
    # name: (lower, upper, initial)
    "c_room_kj_k": (100.0, 1.0e7, 5000.0),
    "alpha_ex_kw_k": (1.0e-4, 2.0, 0.05),
    "heating_gain": (0.0, 10.0, 0.1),
    "q_load_kw": (0.0, 10.0, 0.1),
    "q_ap_kw": (0.0, 10.0, 0.1),
    "q_oc_kw": (0.0, 5.0, 0.1),
    "c_oc_kj_k": (10.0, 5000.0, 200.0),
    "alpha_in_kw_k": (1.0e-3, 2.0, 0.1425),
    "solar_aperture_m2": (0.0, 50.0, 1.0),
}

_DESCRIPTIONS: dict[str, tuple[str, str]] = {
    "c_room_kj_k": ("kJ/K", "thermal capacity of the room C"),
    "alpha_ex_kw_k": ("kW/K", "room-outside heat transfer coefficient alpha_ex"),
    "heating_gain": ("", "coefficient of heating/cooling g (the rho sigma v role of Eq. 1)"),
    "q_load_kw": ("kW", "heat load (Q_oc + Q_ap) x O (O = 1 without an occupancy column)"),
    "q_ap_kw": ("kW", "appliance load into the room air Q_ap x O"),
    "q_oc_kw": ("kW", "occupant load into the occupied region Q_oc x O"),
    "c_oc_kj_k": ("kJ/K", "thermal capacity of the occupied region C_oc"),
    "alpha_in_kw_k": ("kW/K", "occupied-unoccupied coupling alpha_in"),
    "solar_aperture_m2": ("m2", "effective solar aperture a_sol (heat = a_sol x irradiance)"),
}


@dataclass(frozen=True)
class ModelSpec:
    """Which model is fitted and how it is stepped.

    region      : "single" (Eq. 1) or "two" (two-region, conserving form)
    heating     : fit a heating gain (False for a free-floating room)
    gain_unit   : unit of the heating gain (kW/K or '-' for a power column)
    solar       : include the solar extension a_sol I(t)
    sensor      : two-region only: the sensor measures "t_un" (room air) or "t_oc"
    plant_tau_s : the plant tick [s]; the sample step must be a whole multiple of it
    bounds      : overrides of DEFAULT_BOUNDS, name -> (lower, upper, initial)
    fixed       : parameters held at a given value instead of fitted, name -> value

    The anchor. Every term of C dT/dt = ... is a heat flow, so scaling C and all heat
    coefficients by the same factor leaves the temperatures unchanged: from temperatures
    alone only ratios (C/alpha_ex, g/alpha_ex, Q/alpha_ex, ...) are identifiable unless one
    heat flow is known in kW. :meth:`for_data` therefore fixes one parameter by default: the
    gain of a measured *power* at 1 (the measured kW reach the room), otherwise alpha_ex at
    the paper's 0.048 kW/K (Table 2); override it with a known envelope UA value.
    """

    region: Region = "single"
    heating: bool = True
    gain_unit: str = "kW/K"
    solar: bool = False
    sensor: Sensor = "t_un"
    plant_tau_s: float = 30.0
    bounds: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.fixed) - set(self.names()))
        if unknown:
            raise ValueError(f"cannot fix {unknown}: not parameters of this model; known: {list(self.names())}")
        if self.region not in ("single", "two") or self.sensor not in ("t_un", "t_oc"):
            raise ValueError(f"unknown region {self.region!r} or sensor {self.sensor!r}")

    @classmethod
    def for_data(cls, data: CalibrationData, *, anchor: bool = True, **kw: object) -> "ModelSpec":
        """The spec matching a data set's inputs (heating kind, solar on/off) with the default anchor."""
        power = data.heating_kind == "power"
        base: dict[str, object] = dict(heating=data.heating_kind != "none", solar=data.solar_enabled,
                                       gain_unit="-" if power else "kW/K")
        if anchor:
            base["fixed"] = {"heating_gain": 1.0} if power else {"alpha_ex_kw_k": PAPER_PARAMS.alpha_ex_kw_k}
        base.update(kw)
        return cls(**base)  # type: ignore[arg-type]

    def free_names(self) -> tuple[str, ...]:
        """Names of the parameters the optimiser moves (all minus the fixed ones)."""
        return tuple(n for n in self.names() if n not in self.fixed)

    def full_theta(self, free: np.ndarray) -> np.ndarray:
        """The full parameter vector (names() order) from the free one (free_names() order)."""
        it = iter(np.asarray(free, dtype=float))
        return np.array([float(self.fixed[n]) if n in self.fixed else next(it) for n in self.names()])

    def names(self) -> tuple[str, ...]:
        """Names of all model parameters (fixed ones included), in vector order."""
        out = ["c_room_kj_k", "alpha_ex_kw_k"]
        if self.heating:
            out.append("heating_gain")
        out += ["q_load_kw"] if self.region == "single" else ["q_ap_kw", "q_oc_kw", "c_oc_kj_k", "alpha_in_kw_k"]
        if self.solar:
            out.append("solar_aperture_m2")
        return tuple(out)

    def parameters(self) -> tuple[ParamSpec, ...]:
        """Parameter specs with bounds; C's (and C_oc's) lower bound keeps Euler monotone.

        Forward Euler at tau is monotone for tau (alpha_ex + g_drive)/C <= 1 and
        tau alpha_in / C_oc <= 1 (the system matrix is triangular), so the lower bounds are
        raised to tau * (upper bounds of the rates).
        """
        b = {**DEFAULT_BOUNDS, **dict(self.bounds)}
        if self.gain_unit == "-" and "heating_gain" not in self.bounds:
            b["heating_gain"] = (0.0, 5.0, 1.0)   # share of a measured power reaching the air
        rate = b["alpha_ex_kw_k"][1] + (b["heating_gain"][1] if self.heating else 0.0)
        c_lo, c_hi, c_0 = b["c_room_kj_k"]
        b["c_room_kj_k"] = (max(c_lo, self.plant_tau_s * rate), c_hi, c_0)
        o_lo, o_hi, o_0 = b["c_oc_kj_k"]
        b["c_oc_kj_k"] = (max(o_lo, self.plant_tau_s * b["alpha_in_kw_k"][1]), o_hi, o_0)
        out = []
        for n in self.names():
            lo, hi, x0 = b[n]
            if not lo < hi:
                raise ValueError(f"bounds of {n!r}: need lower < upper, got ({lo}, {hi})")
            unit, desc = _DESCRIPTIONS[n]
            if n in self.fixed:
                v = float(self.fixed[n])
                lo, hi, x0 = min(lo, v), max(hi, v), v
            out.append(ParamSpec(n, unit or self.gain_unit, lo, hi, float(np.clip(x0, lo, hi)), desc))
        return tuple(out)

    def substeps(self, step_s: float) -> int:
        """Plant ticks per sample; raises if the sample step is not a whole multiple of the tick."""
        n = int(round(step_s / self.plant_tau_s))
        if n < 1 or abs(n * self.plant_tau_s - step_s) > 1e-9 * step_s:
            raise ValueError(f"sample step {step_s} s is not a whole multiple of plant_tau_s {self.plant_tau_s} s")
        return n


def _unpack(spec: ModelSpec, theta: np.ndarray) -> dict[str, float]:
    d = dict(zip(spec.names(), (float(v) for v in theta)))
    d.setdefault("heating_gain", 0.0)
    d.setdefault("solar_aperture_m2", 0.0)
    return d


def plant_params(spec: ModelSpec, theta: np.ndarray, base: PhysicalParams = PAPER_PARAMS) -> PhysicalParams:
    """The plant's PhysicalParams for a parameter vector.

    Single region: q_oc = q_ap = Q/2 (only the sum Q is identifiable; the split follows the
    paper's Table 2 ratio 0.1 : 0.1), and C_oc is kept below C so that the set validates.
    """
    p = _unpack(spec, theta)
    if spec.region == "single":
        over = dict(c_room_kj_k=p["c_room_kj_k"], alpha_ex_kw_k=p["alpha_ex_kw_k"],
                    q_oc_kw=0.5 * p["q_load_kw"], q_ap_kw=0.5 * p["q_load_kw"],
                    c_oc_kj_k=min(base.c_oc_kj_k, 0.5 * p["c_room_kj_k"]))
    else:
        over = {k: p[k] for k in ("c_room_kj_k", "alpha_ex_kw_k", "q_ap_kw", "q_oc_kw", "c_oc_kj_k", "alpha_in_kw_k")}
    return dataclasses.replace(base, **over)


def heating_heat_kw(
    spec: ModelSpec, theta: np.ndarray, t_room_c: np.ndarray, heating_x: np.ndarray, drive_c: np.ndarray,
    solar_kw_m2: np.ndarray, drive: bool,
) -> np.ndarray:
    """Heat delivered by the heating/cooling input plus the solar extension, H [kW]."""
    p = _unpack(spec, theta)
    g = p["heating_gain"]
    h = g * (drive_c - t_room_c) if drive else g * heating_x
    return h + p["solar_aperture_m2"] * solar_kw_m2


def _composed_system(spec: ModelSpec, theta: np.ndarray, n: int, tau_s: float,
                     drive: bool) -> tuple[np.ndarray, np.ndarray]:
    """(A^n, tau * sum_{j<n} A^j) of the Euler map x+ = A x + tau b, A = I + tau F."""
    p = _unpack(spec, theta)
    g_drive = p["heating_gain"] if drive else 0.0
    if spec.region == "single":
        lam = (p["alpha_ex_kw_k"] + g_drive) / p["c_room_kj_k"]
        log_a = np.log1p(-tau_s * lam)
        an = np.exp(n * log_a)
        s = -np.expm1(n * log_a) / lam if lam > 0 else n * tau_s
        return np.array([[an]]), np.array([[s]])
    c, coc, a_in = p["c_room_kj_k"], p["c_oc_kj_k"], p["alpha_in_kw_k"]
    f = np.array([[-(p["alpha_ex_kw_k"] + g_drive) / c, a_in / c], [0.0, -a_in / coc]])
    a = np.eye(2) + tau_s * f
    power = np.eye(2)
    total = np.zeros((2, 2))
    for _ in range(n):
        total += power
        power = power @ a
    return power, tau_s * total


def _forcing(spec: ModelSpec, theta: np.ndarray, data: CalibrationData, k: int) -> np.ndarray:
    """State-independent part b of dx/dt = F x + b at sample k, shape (n_states, n_days) [K/s]."""
    p = _unpack(spec, theta)
    o = data.occupancy[:, k]
    exo = p["solar_aperture_m2"] * data.solar_kw_m2[:, k]
    exo = exo + (p["heating_gain"] * data.drive_c[:, k] if data.drive else p["heating_gain"] * data.heating_x[:, k])
    env = p["alpha_ex_kw_k"] * data.t_out_c[:, k]
    if spec.region == "single":
        return ((exo + env + p["q_load_kw"] * o) / p["c_room_kj_k"])[None, :]
    return np.stack([(exo + env + p["q_ap_kw"] * o) / p["c_room_kj_k"], p["q_oc_kw"] * o / p["c_oc_kj_k"]])


def simulate(spec: ModelSpec, theta: np.ndarray, data: CalibrationData) -> np.ndarray:
    """Free-run simulation of every day from its measured initial temperature (fast variant).

    Each day starts at its first sample with T = measured and Delta = 0 (two-region) and runs
    on its inputs alone. Returns the sensor temperature [degC], shape (n_days, n_per_day), NaN
    outside each day's run.
    """
    n = spec.substeps(data.step_s)
    tau = data.step_s / n
    m, s = _composed_system(spec, np.asarray(theta, dtype=float), n, tau, data.drive)
    rows = np.arange(data.n_days)
    t0 = data.t_room_c[rows, data.start]
    x = np.zeros((m.shape[0], data.n_days))
    x[0] = t0  # sensor t_oc with Delta = 0 also starts at T_un = measured
    out = np.full(data.t_room_c.shape, np.nan)
    out[rows, data.start] = t0
    k0, k1 = int(data.start.min()), int(data.end.max()) - 1
    for k in range(k0, k1):
        active = (k >= data.start) & (k < data.end - 1)
        if not active.any():
            continue
        b = _forcing(spec, theta, data, k)
        x = np.where(active[None, :], m @ x + s @ b, x)
        y = x[0] if (spec.region == "single" or spec.sensor == "t_un") else x[0] + x[1]
        out[:, k + 1] = np.where(active, y, out[:, k + 1])
    return out


def simulate_plant(spec: ModelSpec, theta: np.ndarray, data: CalibrationData,
                   base: PhysicalParams = PAPER_PARAMS) -> np.ndarray:
    """Reference simulation with the plant's own step functions at every plant tick.

    Same contract as :func:`simulate`; slower (one Python call per tick). The heat H enters
    through Eq. 1's heating/cooling term as the equivalent supply v = 1/(rho sigma),
    u = T + H (module docstring).
    """
    theta = np.asarray(theta, dtype=float)
    n = spec.substeps(data.step_s)
    tau = data.step_s / n
    params = plant_params(spec, theta, base)
    v_unit = 1.0 / params.rho_sigma_kj_m3_k
    rows = np.arange(data.n_days)
    t0 = data.t_room_c[rows, data.start]
    state = RoomState(t_base_c=t0.copy(), delta_k=np.zeros(data.n_days), t_un_c=t0.copy())
    out = np.full(data.t_room_c.shape, np.nan)
    out[rows, data.start] = t0
    for k in range(int(data.start.min()), int(data.end.max()) - 1):
        active = (k >= data.start) & (k < data.end - 1)
        cols = dict(t_out_c=data.t_out_c[:, k], occupied=data.occupancy[:, k])
        for _ in range(n):
            t = state.t_base_c
            heat = heating_heat_kw(spec, theta, t, data.heating_x[:, k], data.drive_c[:, k], data.solar_kw_m2[:, k],
                                   data.drive)
            if spec.region == "single":
                t_next = single_region_step(t, supply_temp_c=t + heat, room_flow_m3_s=v_unit, tau_s=tau,
                                            params=params, **cols)
                new = RoomState(t_base_c=t_next, delta_k=state.delta_k, t_un_c=t_next)
            else:
                new = two_region_step(state, supply_temp_c=t + heat, room_flow_m3_s=v_unit, heater_duty=0.0,
                                      tau_s=tau, params=params, form="conserving", **cols)
            state = RoomState(t_base_c=np.where(active, new.t_base_c, state.t_base_c),
                              delta_k=np.where(active, new.delta_k, state.delta_k),
                              t_un_c=np.where(active, new.t_un_c, state.t_un_c))
        y = state.t_un_c if (spec.region == "single" or spec.sensor == "t_un") else state.t_oc_c
        out[:, k + 1] = np.where(active, y, out[:, k + 1])
    return out


def one_step_ahead(spec: ModelSpec, theta: np.ndarray, data: CalibrationData) -> np.ndarray:
    """One-sample-ahead prediction from the *measured* temperature at every sample.

    Shown only for contrast: its small error says nothing about a model's ability to
    simulate a day (the validation is free-run, docs/calibration.md). Delta = 0 at every restart (two-region).
    Returns shape (n_days, n_per_day), NaN where no prediction is made.
    """
    n = spec.substeps(data.step_s)
    tau = data.step_s / n
    m, s = _composed_system(spec, np.asarray(theta, dtype=float), n, tau, data.drive)
    out = np.full(data.t_room_c.shape, np.nan)
    for k in range(int(data.start.min()), int(data.end.max()) - 1):
        active = (k >= data.start) & (k < data.end - 1)
        x = np.zeros((m.shape[0], data.n_days))
        x[0] = data.t_room_c[:, k]
        x = m @ x + s @ _forcing(spec, theta, data, k)
        y = x[0] if (spec.region == "single" or spec.sensor == "t_un") else x[0] + x[1]
        out[:, k + 1] = np.where(active, y, np.nan)
    return out


def persistence(data: CalibrationData) -> np.ndarray:
    """Baseline prediction: each day's temperature stays at its initial measured value [degC]."""
    rows = np.arange(data.n_days)
    t0 = data.t_room_c[rows, data.start]
    out = np.where(np.isfinite(data.t_room_c), t0[:, None], np.nan)
    return out


def day_rmse(pred: np.ndarray, data: CalibrationData) -> np.ndarray:
    """Per-day RMSE [K] over the scored samples (each run minus its initial sample)."""
    mask = data.score_mask()
    err = np.where(mask, pred - data.t_room_c, 0.0)
    return np.sqrt(np.sum(err**2, axis=1) / np.maximum(mask.sum(axis=1), 1))


def pooled_rmse(pred: np.ndarray, data: CalibrationData) -> float:
    """RMSE [K] pooled over all scored samples of all days."""
    mask = data.score_mask()
    return float(np.sqrt(np.mean((pred[mask] - data.t_room_c[mask]) ** 2)))
