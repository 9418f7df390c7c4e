"""Leave-p-out cross-validation over days (paper §4, "Simulator Validation": p = 5).

For each fold, the model is fitted on the other days and each of the p validation days is
simulated free-run from its measured initial temperature (00:00 or its first complete
sample); the day's RMSE is taken over its later samples.

Fold selection: with n days there are C(n, p) folds (C(16, 5) = 4368). By default a seeded
random subset of ``n_folds`` = 30 distinct folds is used: folds are drawn one at a time as
``numpy.random.default_rng(seed).choice(n, p, replace=False)`` (sorted), duplicates skipped,
until ``n_folds`` distinct ones are collected. ``exhaustive=True`` (or n_folds >= C(n, p))
uses every combination in lexicographic order.

Reported numbers ([K] = [degC] for differences):
* fold RMSE = RMSE pooled over the fold's validation samples;
* ``mean_rmse_c`` / ``sd_rmse_c`` = mean / sample SD (ddof=1) of the fold RMSEs (the paper's
  "RMSE 1.52 (sigma 0.18)" is read as this);
* ``day_mean_rmse_c`` / ``day_sd_rmse_c`` = mean / SD over all (fold, validation day) RMSEs;
* the same for the persistence baseline (temperature stays at its initial value), which
  needs no training and tells whether the model has any skill.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from tqdm import tqdm

from thermalsim.calibrate.data import CalibrationData
from thermalsim.calibrate.errors import CalibrationDataError
from thermalsim.calibrate.fit import fit
from thermalsim.calibrate.model import ModelSpec, day_rmse, persistence, pooled_rmse, simulate

log = logging.getLogger(__name__)


def select_folds(n_days: int, p: int = 5, *, n_folds: int = 30, seed: int = 0,
                 exhaustive: bool = False) -> list[tuple[int, ...]]:
    """Validation-day index tuples of the folds (see module docstring)."""
    if not 1 <= p < n_days:
        raise ValueError(f"leave-p-out needs 1 <= p < number of days, got p={p} with {n_days} day(s)")
    total = math.comb(n_days, p)
    if exhaustive or n_folds >= total:
        return list(combinations(range(n_days), p))
    rng = np.random.default_rng(seed)
    seen: set[tuple[int, ...]] = set()
    out: list[tuple[int, ...]] = []
    while len(out) < n_folds:
        f = tuple(sorted(int(i) for i in rng.choice(n_days, size=p, replace=False)))
        if f not in seen:
            seen.add(f)
            out.append(f)
    return out


@dataclass(frozen=True)
class FoldResult:
    """One fold: its validation days, their RMSEs [K] and the parameters fitted without them."""

    index: int
    validation: tuple[int, ...]
    validation_days: tuple[str, ...]
    rmse_c: float
    day_rmse_c: tuple[float, ...]
    persistence_rmse_c: float
    persistence_day_rmse_c: tuple[float, ...]
    train_rmse_c: float
    theta: tuple[float, ...]


@dataclass(frozen=True)
class CrossValidationResult:
    """All folds plus the summary statistics (module docstring) and the mean CV prediction."""

    spec: ModelSpec
    p: int
    n_days: int
    n_combinations: int
    exhaustive: bool
    seed: int
    folds: tuple[FoldResult, ...]
    prediction_c: np.ndarray     # (n_days, n_per_day): mean validation prediction of each day (NaN if never validated)
    n_validated: np.ndarray      # (n_days,): how many folds validated each day

    @property
    def fold_rmse_c(self) -> np.ndarray:
        return np.array([f.rmse_c for f in self.folds])

    @property
    def mean_rmse_c(self) -> float:
        return float(self.fold_rmse_c.mean())

    @property
    def sd_rmse_c(self) -> float:
        r = self.fold_rmse_c
        return float(r.std(ddof=1)) if r.size > 1 else 0.0

    def _day(self, persistence_: bool = False) -> np.ndarray:
        return np.array([d for f in self.folds for d in (f.persistence_day_rmse_c if persistence_ else f.day_rmse_c)])

    @property
    def day_mean_rmse_c(self) -> float:
        return float(self._day().mean())

    @property
    def day_sd_rmse_c(self) -> float:
        return float(self._day().std(ddof=1))

    @property
    def persistence_mean_rmse_c(self) -> float:
        return float(np.mean([f.persistence_rmse_c for f in self.folds]))

    @property
    def persistence_sd_rmse_c(self) -> float:
        r = np.array([f.persistence_rmse_c for f in self.folds])
        return float(r.std(ddof=1)) if r.size > 1 else 0.0

    @property
    def skill(self) -> float:
        """1 - mean model RMSE / mean persistence RMSE (> 0: better than persistence)."""
        return 1.0 - self.mean_rmse_c / self.persistence_mean_rmse_c

    def summary(self) -> dict[str, float | int | bool]:
        return {
            "p": self.p, "n_days": self.n_days, "n_folds": len(self.folds), "n_combinations": self.n_combinations,
            "exhaustive": self.exhaustive, "seed": self.seed, "mean_rmse_c": self.mean_rmse_c,
            "sd_rmse_c": self.sd_rmse_c, "day_mean_rmse_c": self.day_mean_rmse_c, "day_sd_rmse_c": self.day_sd_rmse_c,
            "persistence_mean_rmse_c": self.persistence_mean_rmse_c,
            "persistence_sd_rmse_c": self.persistence_sd_rmse_c, "skill_vs_persistence": self.skill,
        }


def cross_validate(
    data: CalibrationData, spec: ModelSpec, *, p: int = 5, n_folds: int = 30, seed: int = 0,
    exhaustive: bool = False, progress: bool = False,
) -> CrossValidationResult:
    """Leave-p-out cross-validation over the days of ``data`` (module docstring)."""
    if data.n_days < p + 1:
        raise CalibrationDataError(data.source, "", f"leave-{p}-out needs at least {p + 1} usable days, "
                                                    f"got {data.n_days} ({', '.join(data.day_labels)})")
    folds = select_folds(data.n_days, p, n_folds=n_folds, seed=seed, exhaustive=exhaustive)
    total = math.comb(data.n_days, p)
    log.info("leave-%d-out over %d days: %d of %d folds (%s, seed %d)", p, data.n_days, len(folds), total,
             "exhaustive" if len(folds) == total else "seeded random subset", seed)
    pred_sum = np.zeros(data.t_room_c.shape)
    pred_n = np.zeros(data.n_days, dtype=int)
    results = []
    for i, val in enumerate(tqdm(folds, desc=f"leave-{p}-out folds", unit="fold", disable=not progress)):
        train = [d for d in range(data.n_days) if d not in val]
        tr = fit(data.subset(train), spec, uncertainty=False)
        vd = data.subset(val)
        pred = simulate(spec, tr.theta, vd)
        base = persistence(vd)
        fr = FoldResult(
            index=i, validation=tuple(val), validation_days=vd.day_labels, rmse_c=pooled_rmse(pred, vd),
            day_rmse_c=tuple(float(x) for x in day_rmse(pred, vd)), persistence_rmse_c=pooled_rmse(base, vd),
            persistence_day_rmse_c=tuple(float(x) for x in day_rmse(base, vd)), train_rmse_c=tr.rmse_c,
            theta=tuple(float(x) for x in tr.theta),
        )
        log.debug("fold %d %s: RMSE %.3f K (persistence %.3f K)", i, vd.day_labels, fr.rmse_c, fr.persistence_rmse_c)
        results.append(fr)
        idx = np.asarray(val)
        pred_sum[idx] += np.nan_to_num(pred)
        pred_n[idx] += 1
    with np.errstate(invalid="ignore"):
        mean_pred = np.where(pred_n[:, None] > 0, pred_sum / np.maximum(pred_n, 1)[:, None], np.nan)
    mean_pred = np.where(np.isfinite(data.t_room_c), mean_pred, np.nan)
    cv = CrossValidationResult(spec=spec, p=p, n_days=data.n_days, n_combinations=total,
                               exhaustive=len(folds) == total, seed=seed, folds=tuple(results),
                               prediction_c=mean_pred, n_validated=pred_n)
    log.info("leave-%d-out RMSE %.3f K (sigma %.3f K over %d folds); persistence baseline %.3f K", p, cv.mean_rmse_c,
             cv.sd_rmse_c, len(results), cv.persistence_mean_rmse_c)
    return cv
