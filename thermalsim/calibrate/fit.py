"""Simulation-error (multi-step) least-squares fit, parameter uncertainty, identifiability.

The residuals are free-run simulation errors: every training day is simulated from its
measured initial temperature through the whole day on the measured inputs alone
(:func:`thermalsim.calibrate.model.simulate`) and compared with the measured temperature at
every later sample. That is what the validation scores, so the fit optimises it directly. A
one-step-ahead (equation-error) fit would give a tiny RMSE that says nothing about a day's
simulation; it is reported for contrast only.

Uncertainty
-----------
* Jacobian standard errors: cov = s^2 (J^T J)^-1 with s^2 = RSS / (N - p) over the
  estimated parameters (neither fixed nor at a bound), computed from the SVD of the
  relative-sensitivity Jacobian J diag(|theta|); a singular value below ``NULL_SV_RTOL``
  times the largest is an exact null direction and gives an infinite SE instead of a
  meaningless number. Simulation residuals are autocorrelated within a day (and each day
  starts from a noisy measured value), so these SE are optimistic.
* Day bootstrap (:func:`bootstrap`): refits on days resampled with replacement; its
  percentile interval respects the day-to-day variation and is the more honest one.

Identifiability: a parameter is *identifiable* when it is not at a bound and its relative
Jacobian SE is at most ``max_rel_se`` (default 0.5, i.e. distinguishable from 0 at about
2 sigma); with a bootstrap it is further marked *poorly determined* if the bootstrap SD
exceeds ``max_rel_se`` of its value. The condition number of J diag(|theta|) and its
weakest singular direction say which parameters trade off against each other.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from thermalsim.calibrate.data import CalibrationData
from thermalsim.calibrate.model import ModelSpec, day_rmse, one_step_ahead, pooled_rmse, simulate

log = logging.getLogger(__name__)

#: Initial capacities tried by the multi-start [kJ/K] (the other parameters start at their
#: defaults); the best final cost wins. Documented, deterministic.
DEFAULT_START_CAPACITIES_KJ_K: tuple[float, ...] = (5.0e3, 5.0e4, 5.0e5)


@dataclass(frozen=True)
class ParameterEstimate:
    """One model parameter with its uncertainty.

    se        : Jacobian standard error (0 if fixed, NaN at a bound, inf if not estimable)
    ci_low/ci_high : value -/+ 1.96 se
    boot_low/boot_high/boot_sd : day-bootstrap 2.5/97.5 percentiles and SD (NaN if not run)
    """

    name: str
    unit: str
    value: float
    se: float
    at_bound: bool
    identifiable: bool
    description: str
    fixed: bool = False
    boot_low: float = float("nan")
    boot_high: float = float("nan")
    boot_sd: float = float("nan")
    lower: float = float("nan")       # the box bounds the fit used
    upper: float = float("nan")
    bound_side: str = ""              # "lower" / "upper" when at_bound

    @property
    def rel_se(self) -> float:
        return abs(self.se / self.value) if self.value != 0 else float("inf")

    @property
    def ci_low(self) -> float:
        return self.value - 1.96 * self.se

    @property
    def ci_high(self) -> float:
        return self.value + 1.96 * self.se

    #: False when the day bootstrap spreads more than max_rel_se (None: no bootstrap run)
    boot_determined: bool | None = None

    @property
    def status(self) -> str:
        """'fixed (anchor)', 'at lower/upper bound', 'identifiable', 'NOT identifiable' or
        'poorly determined (bootstrap)'. A parameter at a bound is never 'identifiable': the
        data push it beyond the box, so its value is the bound's, not the data's."""
        if self.fixed:
            return "fixed (anchor)"
        if self.at_bound:
            return f"at {self.bound_side} bound" if self.bound_side else "at bound"
        if not self.identifiable:
            return "NOT identifiable"
        return "poorly determined (bootstrap)" if self.boot_determined is False else "identifiable"


@dataclass(frozen=True)
class DerivedQuantity:
    """A combination of parameters that does not depend on the anchor, with a delta-method SE."""

    name: str
    unit: str
    value: float
    se: float
    description: str
    boot_low: float = float("nan")
    boot_high: float = float("nan")


@dataclass(frozen=True)
class FitResult:
    """A fitted model on some days (theta: all parameters, in spec.names() order)."""

    spec: ModelSpec
    theta: np.ndarray
    estimates: tuple[ParameterEstimate, ...]
    days: tuple[str, ...]
    rmse_c: float                     # pooled free-run simulation RMSE over the fitted days [K]
    day_rmse_c: np.ndarray            # per fitted day [K]
    one_step_rmse_c: float            # one-step-ahead RMSE (contrast only) [K]
    residual_sd_c: float              # s = sqrt(RSS / (N - p)) [K]
    n_residuals: int
    covariance: np.ndarray            # over all parameters; 0 for fixed, NaN at bounds, inf if not estimable
    condition_number: float           # of the relative-sensitivity Jacobian J diag(|theta|), free parameters
    weakest_direction: dict[str, float] = field(default_factory=dict)
    success: bool = True
    message: str = ""
    nfev: int = 0
    boot_thetas: np.ndarray | None = None   # (n_boot, n_params) day-bootstrap refits, if run

    @property
    def names(self) -> tuple[str, ...]:
        return self.spec.names()

    @property
    def identifiable(self) -> bool:
        """True if every fitted parameter (neither fixed nor at a bound) is identifiable."""
        return all(e.identifiable for e in self.estimates if not (e.fixed or e.at_bound))

    def value(self, name: str) -> float:
        return float(self.theta[self.names.index(name)])

    def estimate(self, name: str) -> ParameterEstimate:
        return self.estimates[self.names.index(name)]

    def derived(self) -> tuple[DerivedQuantity, ...]:
        """Anchor-free combinations: C/alpha_ex and the steady-state effects per unit input."""
        names = self.names
        th = self.theta
        ia = names.index("alpha_ex_kw_k")
        out = []

        def ratio(num: str, scale: float, name: str, unit: str, desc: str) -> None:
            i = names.index(num)
            v = th[i] / th[ia] * scale
            grad = np.zeros(th.size)
            grad[i] = scale / th[ia]
            grad[ia] = -th[i] * scale / th[ia] ** 2
            sub = [k for k in range(th.size) if grad[k] != 0 and not self.estimates[k].fixed]
            if any(self.estimates[k].at_bound for k in sub):
                se = float("nan")
            else:
                g = grad[sub]
                c = self.covariance[np.ix_(sub, sub)]
                se = float(np.sqrt(abs(g @ c @ g))) if np.all(np.isfinite(c)) else float("inf")
            lo = hi = float("nan")
            if self.boot_thetas is not None and len(self.boot_thetas):
                b = self.boot_thetas[:, i] / self.boot_thetas[:, ia] * scale
                lo, hi = (float(x) for x in np.percentile(b, [2.5, 97.5]))
            out.append(DerivedQuantity(name, unit, float(v), se, desc, lo, hi))

        ratio("c_room_kj_k", 1.0 / 3600.0, "time_constant_h", "h", "envelope time constant C / alpha_ex")
        if "heating_gain" in names:
            unit = "K per K of proxy" if self.spec.gain_unit == "kW/K" else "K per kW"
            ratio("heating_gain", 1.0, "heating_effect", unit, "steady-state rise per unit heating input g / alpha_ex")
        for q in ("q_load_kw", "q_ap_kw", "q_oc_kw"):
            if q in names:
                ratio(q, 1.0, f"{q[:-3]}_effect_k", "K", f"steady-state rise from {q} (/ alpha_ex)")
        if "solar_aperture_m2" in names:
            ratio("solar_aperture_m2", 1.0, "solar_effect", "K per kW/m2", "steady-state rise per kW/m2 (a_sol / alpha_ex)")
        return tuple(out)


def residuals(spec: ModelSpec, theta: np.ndarray, data: CalibrationData, mask: np.ndarray | None = None) -> np.ndarray:
    """Free-run simulation error at every scored sample, flattened [K] (theta: all parameters)."""
    m = data.score_mask() if mask is None else mask
    return (simulate(spec, theta, data) - data.t_room_c)[m]


def _jacobian(spec: ModelSpec, theta: np.ndarray, data: CalibrationData, free: np.ndarray,
              lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Central-difference Jacobian of the residuals w.r.t. the parameters in ``free`` (one-sided at a bound)."""
    mask = data.score_mask()
    r0 = residuals(spec, theta, data, mask)
    jac = np.empty((r0.size, free.size))
    for col, i in enumerate(free):
        h = 1e-5 * max(abs(theta[i]), 1e-3 * (ub[i] - lb[i]), 1e-10)
        up, dn = theta.copy(), theta.copy()
        up[i] = min(theta[i] + h, ub[i])
        dn[i] = max(theta[i] - h, lb[i])
        jac[:, col] = (residuals(spec, up, data, mask) - residuals(spec, dn, data, mask)) / (up[i] - dn[i])
    return jac


#: Singular values of the relative-sensitivity Jacobian below this fraction of the largest
#: are treated as exact null directions (structural non-identifiability).
NULL_SV_RTOL = 1e-9


def _uncertainty(names: tuple[str, ...], theta: np.ndarray, jac: np.ndarray, est: np.ndarray, rss: float,
                 ) -> tuple[np.ndarray, np.ndarray, float, dict[str, float]]:
    """(se, covariance, condition number, weakest direction) over the estimated parameters ``est``.

    Works on the relative-sensitivity Jacobian Js = J diag(|theta|) (scale-free), with
    cov = s^2 D (Js^T Js)^-1 D, D = diag(|theta|); exact null directions give inf.
    """
    p = theta.size
    cov = np.full((p, p), np.nan)
    se = np.full(p, np.nan)
    if est.size == 0:
        return se, cov, float("nan"), {}
    s2 = rss / max(jac.shape[0] - est.size, 1)
    scale = np.where(theta[est] != 0, np.abs(theta[est]), 1.0)
    js = jac * scale
    _, sv, vt = np.linalg.svd(js, full_matrices=False)
    v = vt.T
    null = sv <= NULL_SV_RTOL * sv[0] if sv[0] > 0 else np.ones_like(sv, dtype=bool)
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, sv) ** 2)
    c = (v * inv) @ v.T * s2 * np.outer(scale, scale)
    if null.any():
        bad = np.abs(v[:, null]).max(axis=1) > 1e-6
        c[bad, :] = np.inf
        c[:, bad] = np.inf
    cov[np.ix_(est, est)] = c
    se[est] = np.sqrt(np.abs(np.diag(c)))
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    weakest = {names[est[a]]: float(v[a, -1]) for a in range(est.size)}
    return se, cov, cond, weakest


def _fit_once(spec: ModelSpec, data: CalibrationData, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray,
              max_nfev: int | None):
    mask = data.score_mask()
    return least_squares(lambda fr: residuals(spec, spec.full_theta(fr), data, mask), x0, bounds=(lb, ub),
                         x_scale="jac", method="trf", max_nfev=max_nfev)


def fit(
    data: CalibrationData, spec: ModelSpec, *, x0: Sequence[float] | np.ndarray | None = None,
    start_capacities_kj_k: Sequence[float] = DEFAULT_START_CAPACITIES_KJ_K, max_rel_se: float = 0.5,
    max_nfev: int | None = 2000, uncertainty: bool = True,
) -> FitResult:
    """Fit the model to every day of ``data`` by free-run simulation error (scipy TRF, bounds).

    x0 : one start vector of all parameters (skips the multi-start), else the default
         initial values with each of ``start_capacities_kj_k`` for C.
    max_rel_se : identifiable means relative SE <= this (and not at a bound).
    uncertainty : compute Jacobian standard errors (False: faster, for folds and bootstrap).
    """
    ps = spec.parameters()
    names = spec.names()
    free_idx = np.array([i for i, n in enumerate(names) if n not in spec.fixed], dtype=int)
    lb_all = np.array([p.lower for p in ps])
    ub_all = np.array([p.upper for p in ps])
    lb, ub = lb_all[free_idx], ub_all[free_idx]
    if x0 is not None:
        starts = [np.clip(np.asarray(x0, dtype=float)[free_idx], lb, ub)]
    else:
        base = np.array([p.initial for p in ps])
        starts = []
        for c in start_capacities_kj_k:
            s = base.copy()
            s[0] = c
            starts.append(np.clip(s[free_idx], lb, ub))
    best = None
    for s in starts:
        res = _fit_once(spec, data, s, lb, ub, max_nfev)
        log.debug("start %s -> cost %.6g (%s, %d evaluations)", np.round(s, 4), res.cost, res.message, res.nfev)
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None
    span = ub - lb
    x = best.x.copy()
    # TRF stops short of a bound by its tolerances: within 0.1 % of the bound's magnitude (or
    # 1e-6 of the range for a bound at 0) counts as at the bound
    lo_tol = np.maximum(1e-3 * np.abs(lb), 1e-6 * span)
    hi_tol = np.maximum(1e-3 * np.abs(ub), 1e-6 * span)
    lo_hit = (x - lb <= lo_tol) | (best.active_mask < 0)
    hi_hit = (ub - x <= hi_tol) | (best.active_mask > 0)
    x[lo_hit], x[hi_hit] = lb[lo_hit], ub[hi_hit]   # report a parameter at a bound as the bound itself
    free_at_bound = lo_hit | hi_hit
    side_free = np.where(hi_hit, "upper", np.where(lo_hit, "lower", ""))
    side = np.full(len(names), "", dtype=object)
    side[free_idx] = side_free
    theta = spec.full_theta(x)
    rss = float(np.sum(residuals(spec, theta, data) ** 2))
    at_bound = np.zeros(theta.size, dtype=bool)
    at_bound[free_idx] = free_at_bound
    fixed = np.array([n in spec.fixed for n in names])
    est = np.flatnonzero(~fixed & ~at_bound)
    if uncertainty:
        jac = _jacobian(spec, theta, data, est, lb_all, ub_all)
        se, cov, cond, weakest = _uncertainty(names, theta, jac, est, rss)
    else:
        se, cov, cond, weakest = np.full(theta.size, np.nan), np.full((theta.size,) * 2, np.nan), float("nan"), {}
    se[fixed] = 0.0
    cov[fixed, :] = 0.0
    cov[:, fixed] = 0.0
    estimates = []
    for i, p in enumerate(ps):
        rel = abs(se[i] / theta[i]) if theta[i] != 0 else np.inf
        ident = bool(fixed[i] or (not at_bound[i] and (not uncertainty or (np.isfinite(se[i]) and rel <= max_rel_se))))
        estimates.append(ParameterEstimate(p.name, p.unit, float(theta[i]), float(se[i]), bool(at_bound[i]), ident,
                                           p.description, fixed=bool(fixed[i]), lower=float(p.lower),
                                           upper=float(p.upper), bound_side=str(side[i])))
    pred = simulate(spec, theta, data)
    osa = one_step_ahead(spec, theta, data)
    n_res = data.n_scored
    result = FitResult(
        spec=spec, theta=theta, estimates=tuple(estimates), days=data.day_labels, rmse_c=pooled_rmse(pred, data),
        day_rmse_c=day_rmse(pred, data), one_step_rmse_c=pooled_rmse(osa, data),
        residual_sd_c=float(np.sqrt(rss / max(n_res - est.size, 1))), n_residuals=n_res,
        covariance=cov, condition_number=cond, weakest_direction=weakest, success=bool(best.success),
        message=str(best.message), nfev=int(best.nfev),
    )
    log.debug("fit %s on %d day(s): RMSE %.3f K, %s", spec.region, data.n_days, result.rmse_c,
              ", ".join(f"{e.name}={e.value:.4g}" for e in estimates))
    return result


@dataclass(frozen=True)
class BootstrapResult:
    """Day-bootstrap refits: one row of parameters per resample."""

    thetas: np.ndarray   # (n_boot, n_params)
    seed: int

    def percentile(self, q: float) -> np.ndarray:
        return np.percentile(self.thetas, q, axis=0)


def bootstrap(data: CalibrationData, spec: ModelSpec, full: FitResult, *, n_boot: int = 50, seed: int = 0,
              progress: bool = False) -> BootstrapResult:
    """Refit on ``n_boot`` resamples of the days (with replacement), warm-started at ``full``.

    The generator is ``numpy.random.default_rng(seed)``: the same seed gives the same intervals.
    """
    rng = np.random.default_rng(seed)
    thetas = np.empty((n_boot, full.theta.size))
    log.info("day bootstrap: %d refits on resampled days (seed %d)", n_boot, seed)
    for b in tqdm(range(n_boot), desc="bootstrap", unit="refit", disable=not progress, leave=False):
        idx = rng.integers(0, data.n_days, size=data.n_days)
        r = fit(data.subset(idx), spec, x0=full.theta, uncertainty=False)
        thetas[b] = r.theta
    return BootstrapResult(thetas=thetas, seed=seed)


def with_bootstrap(result: FitResult, boot: BootstrapResult, *, max_rel_se: float = 0.5) -> FitResult:
    """A copy of ``result`` whose estimates carry the bootstrap percentiles and SD.

    A parameter whose bootstrap SD exceeds ``max_rel_se`` times its value is marked
    'poorly determined (bootstrap)' even if its Jacobian SE is small: the Jacobian ignores
    the within-day correlation of simulation errors, the day bootstrap does not.
    """
    lo, hi = boot.percentile(2.5), boot.percentile(97.5)
    sd = boot.thetas.std(axis=0, ddof=1) if boot.thetas.shape[0] > 1 else np.full(result.theta.size, np.nan)
    est = []
    for i, e in enumerate(result.estimates):
        if e.fixed:
            est.append(e)
            continue
        determined = bool(np.isfinite(sd[i]) and e.value != 0 and sd[i] <= max_rel_se * abs(e.value))
        est.append(replace(e, boot_low=float(lo[i]), boot_high=float(hi[i]), boot_sd=float(sd[i]),
                           boot_determined=determined))
    return replace(result, estimates=tuple(est), boot_thetas=boot.thetas.copy())
