"""Outdoor-temperature forecast error: BOPTEST's AR(1) uncertainty model.

The second error source of the design (§4): the controller's outdoor-temperature
forecast is the true one minus an error that grows with lead time, as in BOPTEST's
``temperature_uncertainty`` scenarios [1, 2]. At hourly lead times ``k = 0, 1, ...``

    e_0     ~ N(F0, K0^2)
    e_{k+1} ~ N(F * e_k + mu, K^2)                                   ([1], [2])

and the uncertain forecast is ``T_forecast = T_true - e`` (BOPTEST subtracts the error).
The parameters per level are BOPTEST's ``forecast/forecast_uncertainty_params.json``
(:data:`TEMPERATURE_FORECAST_ERROR_PARAMETERS`, copied unchanged; level ``"none"`` is
zero error). They were identified from hourly forecasts, so the error is generated on
an hourly grid anchored at the hour at or before the forecast is issued and
interpolated linearly to other forecast times (BOPTEST interpolates the erroneous
hourly forecast; ThermalSim interpolates the error and keeps the sub-hourly shape of
the deterministic forecast — a documented deviation). BOPTEST allows at most 48 h of
horizon in these scenarios; so does this module.

Seeding (BOPTEST): the seed of a forecast is the scenario seed plus the current
simulation time in seconds, and the error is regenerated only when the hour changes.
:func:`forecast_error_rng` gives ``default_rng(seed + t)`` with ``t`` floored to the
hour (``hold_s=3600``), so every request within one hour sees the same error whatever
its minute; ``hold_s=1`` uses the exact time. numpy's PCG64 is used, not BOPTEST's
global MT19937 (``np.random.seed``), so the numbers differ from BOPTEST's while the
distribution is the same.

Sign: BOPTEST's code computes ``forecast - error`` (followed here), while its design
document writes ``X + e``; the two differ only in the sign of the bias of ``"medium"``
and ``"high"`` (F0 = 0.15 and -0.58 K, mu = -0.015 K).

References
----------
[1] ibpsa/project1-boptest: ``forecast/error_emulator.py``
    (``predict_temperature_error_AR1``, L. Zabala, W. Zheng), ``forecast/forecaster.py``,
    ``forecast/forecast_uncertainty_params.json`` and ``testcase.py`` (seed + time);
    design notes in ``docs/design/source/forecasts.rst``.
[2] W. Zheng, L. Zabala, J. Febres, D. Blum, Z. Wang, "Quantifying and simulating the
    weather forecast uncertainty for advanced building control", Journal of Building
    Performance Simulation (2025) 1–16. doi:10.1080/19401493.2025.2453537
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "TEMPERATURE_FORECAST_ERROR_PARAMETERS",
    "ERROR_STEP_S",
    "MAX_HORIZON_S",
    "temperature_forecast_error",
    "apply_forecast_error",
    "forecast_error_rng",
]

TEMPERATURE_FORECAST_ERROR_PARAMETERS: dict[str, dict[str, float]] = {
    "none": {"F0": 0.0, "K0": 0.0, "F": 0.0, "K": 0.0, "mu": 0.0},
    "low": {"F0": 0.0, "K0": 0.6, "F": 0.92, "K": 0.4, "mu": 0.0},
    "medium": {"F0": 0.15, "K0": 1.2, "F": 0.93, "K": 0.6, "mu": 0.0},
    "high": {"F0": -0.58, "K0": 1.5, "F": 0.95, "K": 0.7, "mu": -0.015},
}
"""AR(1) parameters per uncertainty level, from BOPTEST
``forecast/forecast_uncertainty_params.json`` ("temperature"; commit 9bf3419). F0, K0:
mean and standard deviation of the first error [K]; F: autocorrelation per hour [-];
K: standard deviation of the innovation [K]; mu: mean of the innovation [K]."""

ERROR_STEP_S: int = 3600
"""Lead-time step of the AR(1) error [s] (the models are hourly)."""

MAX_HORIZON_S: int = 48 * 3600
"""Longest forecast horizon accepted with a non-zero level [s] (BOPTEST's limit)."""


def _params(level: str) -> dict[str, float]:
    try:
        return TEMPERATURE_FORECAST_ERROR_PARAMETERS[level]
    except KeyError:
        raise ValueError(
            f"unknown temperature uncertainty level {level!r}; "
            f"use one of {sorted(TEMPERATURE_FORECAST_ERROR_PARAMETERS)}"
        ) from None


def temperature_forecast_error(
    horizon_steps: int, level: str, rng: np.random.Generator
) -> np.ndarray:
    """AR(1) forecast error at hourly lead times (BOPTEST ``predict_temperature_error_AR1``).

    Parameters
    ----------
    horizon_steps : int
        Number of hourly points ``K`` (lead times 0, 1, ..., K - 1 h), ``<= 49``.
    level : {"none", "low", "medium", "high"}
        Uncertainty level (:data:`TEMPERATURE_FORECAST_ERROR_PARAMETERS`).
    rng : numpy.random.Generator
        Source of the normal draws (not used for ``"none"``).

    Returns
    -------
    numpy.ndarray
        ``(K,)`` error ``e_k`` [K]; the forecast is ``T_true - e``.
    """
    k_steps = int(horizon_steps)
    if k_steps < 0:
        raise ValueError("horizon_steps must be >= 0")
    p = _params(level)
    if level == "none" or k_steps == 0:
        return np.zeros(k_steps)
    if (k_steps - 1) * ERROR_STEP_S > MAX_HORIZON_S:
        raise ValueError(
            f"{k_steps} hourly points exceed BOPTEST's {MAX_HORIZON_S // 3600} h limit "
            "for temperature uncertainty"
        )
    z = rng.standard_normal(k_steps)
    e = np.empty(k_steps)
    e[0] = p["F0"] + p["K0"] * z[0]
    for i in range(1, k_steps):
        e[i] = p["F"] * e[i - 1] + p["mu"] + p["K"] * z[i]
    return e


def apply_forecast_error(
    forecast_c: np.ndarray,
    level: str,
    rng: np.random.Generator,
    *,
    step_s: float = 3600.0,
    start_offset_s: float = 0.0,
) -> np.ndarray:
    """Add the AR(1) error to a deterministic outdoor-temperature forecast.

    Parameters
    ----------
    forecast_c : array_like
        ``(N,)`` forecast outdoor temperature [°C]; value ``j`` is for time
        ``start_offset_s + j * step_s`` after the error's anchor hour.
    level : {"none", "low", "medium", "high"}
        Uncertainty level.
    rng : numpy.random.Generator
        E.g. :func:`forecast_error_rng` of the scenario seed and the issue time.
    step_s : float
        Spacing of the forecast values [s] (3600 hourly, 600 for the MPC).
    start_offset_s : float
        Time of the first value after the anchor hour [s], in ``[0, 3600)`` for a
        forecast issued within that hour (e.g. 1200 at hh:20).

    Returns
    -------
    numpy.ndarray
        ``(N,)`` ``forecast_c - e(t_j)`` [°C], ``e`` interpolated linearly between the
        hourly AR(1) points. ``"none"`` returns a copy of ``forecast_c``.
    """
    f = np.asarray(forecast_c, dtype=np.float64)
    if f.ndim != 1:
        raise ValueError("forecast_c must be 1-D")
    if step_s <= 0 or start_offset_s < 0:
        raise ValueError("step_s must be > 0 and start_offset_s >= 0")
    _params(level)
    if level == "none" or f.size == 0:
        return f.copy()
    times = start_offset_s + step_s * np.arange(f.size)
    n_hours = int(math.floor(times[-1] / ERROR_STEP_S)) + 2
    if times[-1] - start_offset_s > MAX_HORIZON_S:
        raise ValueError(
            f"forecast spans {(times[-1] - start_offset_s) / 3600:g} h; temperature "
            f"uncertainty is limited to {MAX_HORIZON_S // 3600} h (BOPTEST)"
        )
    e = temperature_forecast_error(n_hours, level, rng)
    err = np.interp(times, ERROR_STEP_S * np.arange(n_hours), e)
    return f - err


def forecast_error_rng(
    scenario_seed: int, sim_time_s: float, *, hold_s: int = ERROR_STEP_S
) -> np.random.Generator:
    """Generator for the forecast error issued at ``sim_time_s`` (BOPTEST seeding).

    Parameters
    ----------
    scenario_seed : int
        Scenario seed (>= 0).
    sim_time_s : float
        Simulated time of the forecast request [s] since the start of the run.
    hold_s : int
        The error is held for this long [s]: the seed uses ``sim_time_s`` floored to a
        multiple of ``hold_s`` (3600: BOPTEST's regeneration at each new hour; 1: the
        exact time).

    Returns
    -------
    numpy.random.Generator
        ``numpy.random.default_rng(scenario_seed + floor(sim_time_s / hold_s) * hold_s)``.
    """
    if scenario_seed < 0 or sim_time_s < 0 or hold_s < 1:
        raise ValueError("scenario_seed and sim_time_s must be >= 0, hold_s >= 1")
    t = int(math.floor(sim_time_s / hold_s)) * int(hold_s)
    return np.random.default_rng(int(scenario_seed) + t)
