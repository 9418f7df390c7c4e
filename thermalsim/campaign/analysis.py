"""Campaign results: robustness (Eq. 14) per strategy and error level, perfect-prediction
means, bootstrap intervals over days, and the paper's figures.

For each (date, strategy) the 0 % run is the reference; the runs at error e are compared with
it by :func:`thermalsim.metrics.within_limits` (±20 kWh AND ±5 pp, Eq. 14 in [1]). Per
(strategy, e) we report the mean over days of robust %, its standard deviation over days, the
share of all erroneous runs inside the acceptable region, the spreads of energy and discomfort
over patterns, why runs fell outside (energy, comfort or both), and whether the rows were
shared (a strategy that reads no occupancy forecast is simulated once per date).

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018), §4.4-§5.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from thermalsim.metrics.kpis import robustness_summary, within_limits
from thermalsim.outputs import atomic_path, ensure_dir

ENERGY, DISC = "ener_tot_kwh", "disc_pct_pooled"
ENERGY_TOL_KWH, DISC_TOL_PP = 20.0, 5.0


def per_day_robustness(table: pd.DataFrame, *, energy_tol_kwh: float = ENERGY_TOL_KWH,
                       discomfort_tol_pp: float = DISC_TOL_PP, disc_key: str = DISC) -> pd.DataFrame:
    """One row per (date, strategy, error level > 0): Eq. 14 over that day's patterns, plus
    how many runs failed the energy test, the comfort test, or both."""
    rows = []
    for (date, strat), g in table.groupby(["date", "strategy"], sort=True):
        ref = g[g["error_pct"] == 0]
        if ref.empty:
            continue
        e_ref, d_ref = float(ref[ENERGY].iloc[0]), float(ref[disc_key].iloc[0])
        for e, ge in g[g["error_pct"] > 0].groupby("error_pct"):
            en, dc = ge[ENERGY].to_numpy(float), ge[disc_key].to_numpy(float)
            s = robustness_summary(en, dc, e_ref, d_ref, energy_tol_kwh, discomfort_tol_pp)
            inside = within_limits(en, dc, e_ref, d_ref, energy_tol_kwh, discomfort_tol_pp)
            ok_e = within_limits(en, np.full_like(dc, d_ref), e_ref, d_ref, energy_tol_kwh, discomfort_tol_pp)
            ok_d = within_limits(np.full_like(en, e_ref), dc, e_ref, d_ref, energy_tol_kwh, discomfort_tol_pp)
            rows.append({"date": date, "strategy": strat, "error_pct": float(e), **s, "n_inside": int(inside.sum()),
                         "n_out_energy": int((~ok_e).sum()), "n_out_comfort": int((~ok_d).sum()),
                         "shared": bool((ge["shared_from"].astype(str) != "").all()) if "shared_from" in ge else False})
    return pd.DataFrame(rows)


def robustness_table(table: pd.DataFrame, **kw) -> pd.DataFrame:
    """Per (strategy, error level): robust % mean and std over days, inside %, spreads."""
    per_day = per_day_robustness(table, **kw)
    if per_day.empty:
        return per_day
    out = per_day.groupby(["strategy", "error_pct"]).agg(
        n_days=("date", "nunique"), robust_mean_pct=("robust_pct", "mean"),
        robust_std_pct=("robust_pct", lambda x: float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")),
        n_runs=("n_runs", "sum"), n_inside=("n_inside", "sum"), n_out_energy=("n_out_energy", "sum"),
        n_out_comfort=("n_out_comfort", "sum"), ener_std_kwh=("ener_std_kwh", "mean"),
        disc_std_pp=("disc_std_pp", "mean"), shared=("shared", "all"),
    ).reset_index()
    out["inside_pct"] = 100.0 * out["n_inside"] / out["n_runs"]
    return out


def perfect_prediction_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per strategy at 0 % error: mean energy, discomfort (also beyond 0.01 K and ISO), and
    room-limit violations over days."""
    t = table[table["error_pct"] == 0]
    agg = {"n_days": ("date", "nunique"), "energy_mean_kwh": (ENERGY, "mean"), "disc_mean_pct": (DISC, "mean")}
    for col, name in (("disc_pct_pooled_tol001", "disc_tol001_mean_pct"), ("disc_pct_iso_pooled", "disc_iso_mean_pct"),
                      ("lim_viol_kh", "lim_viol_mean_kh"), ("lim_viol_max_k", "lim_viol_max_k")):
        if col in t:
            agg[name] = (col, "max" if name == "lim_viol_max_k" else "mean")
    return t.groupby("strategy").agg(**agg).reset_index()


def bootstrap_ci(per_day: pd.DataFrame, stat: Callable[[pd.DataFrame], float] | None = None, *,
                 value: str | None = None, num: str | None = None, den: str | None = None, n_boot: int = 2000,
                 seed: int = 2018, level: float = 0.95) -> tuple[float, float, float]:
    """(estimate, low, high): a statistic over days and its percentile bootstrap interval,
    resampling whole days with replacement (seeded; ``n_boot`` resamples).

    ``per_day`` has one row per date. The statistic is the mean of column ``value`` over days,
    or the ratio sum(num) / sum(den) in percent (e.g. runs inside the acceptable region), or,
    with ``stat``, any function of a per-day frame (slower). One day: (estimate, nan, nan).
    """
    n = len(per_day)
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n)) if n > 1 else None
    if value is not None:
        v = per_day[value].to_numpy(float)
        est = float(np.mean(v))
        draws = v[idx].mean(axis=1) if idx is not None else None
    elif num is not None and den is not None:
        a, b = per_day[num].to_numpy(float), per_day[den].to_numpy(float)
        est = 100.0 * a.sum() / b.sum() if b.sum() else float("nan")
        if idx is not None:
            with np.errstate(invalid="ignore", divide="ignore"):
                draws = 100.0 * a[idx].sum(axis=1) / b[idx].sum(axis=1)
        else:
            draws = None
    elif stat is not None:
        est = float(stat(per_day))
        draws = np.array([stat(per_day.iloc[i]) for i in idx]) if idx is not None else None
    else:
        raise ValueError("give value=, num= and den=, or stat=")
    if draws is None:
        return est, float("nan"), float("nan")
    draws = draws[np.isfinite(draws)]
    if draws.size == 0:
        return est, float("nan"), float("nan")
    lo, hi = np.percentile(draws, [50 * (1 - level), 100 - 50 * (1 - level)])
    return est, float(lo), float(hi)


def per_day_means(table: pd.DataFrame, strategy: str, level: float, col: str) -> pd.DataFrame:
    """One row per date: the mean of ``col`` over the strategy's runs at that level."""
    g = table[(table["strategy"] == strategy) & (table["error_pct"] == level)]
    return g.groupby("date", as_index=False)[col].mean()


def write_tables(table: pd.DataFrame, out_dir: Path) -> dict[str, Path]:
    """robustness.csv, robustness_per_day.csv and perfect_prediction.csv next to results.csv."""
    out = ensure_dir(out_dir)
    written = {}
    for name, frame in (("robustness", robustness_table(table)), ("robustness_per_day", per_day_robustness(table)),
                        ("perfect_prediction", perfect_prediction_table(table))):
        with atomic_path(out / f"{name}.csv") as tmp:
            frame.to_csv(tmp, index=False)
        written[name] = out / f"{name}.csv"
    return written


# ---------------------------------------------------------------------------------------------
# figures (matplotlib, Agg, no global pyplot state)

def _figure(w: float, h: float, nrows: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, 1, squeeze=False)[:, 0]


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def plot_energy_discomfort(table: pd.DataFrame, path: Path, title: str, flagged: Sequence[str] = ()) -> Path:
    """Energy vs discomfort at perfect prediction, one point per day (the paper's Figs. 6, 9)."""
    fig, (ax,) = _figure(6.5, 4.6)
    perfect = table[table["error_pct"] == 0]
    for strat, g in perfect.groupby("strategy"):
        label = strat + (" (violates the room limits)" if strat in flagged else "")
        ax.scatter(g[ENERGY], g[DISC], label=label, alpha=0.8, marker="x" if strat in flagged else "o")
    ax.set_xlabel("energy per day [kWh]")
    ax.set_ylabel("discomfort D% [% of occupied samples]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_robustness(rob: pd.DataFrame, path: Path, title: str, strategies: Sequence[str]) -> Path:
    """Robustness (mean ± std over days) and spread vs error level (the paper's Figs. 7, 10)."""
    fig, (a1, a2) = _figure(6.5, 6.4, nrows=2)
    for strat, g in rob[rob["strategy"].isin(strategies)].groupby("strategy"):
        a1.errorbar(g["error_pct"], g["robust_mean_pct"], yerr=g["robust_std_pct"].fillna(0), marker="o", capsize=3,
                    label=strat)
        a2.plot(g["error_pct"], g["ener_std_kwh"], marker="o", label=f"{strat} energy [kWh]")
        a2.plot(g["error_pct"], g["disc_std_pp"], marker="s", ls="--", label=f"{strat} discomfort [pp]")
    a1.set_ylabel("robust [% of runs within ±20 kWh and ±5 pp]")
    a1.set_ylim(-5, 105)
    a1.set_title(title, fontsize=10)
    a2.set_xlabel("occupancy prediction error [%]")
    a2.set_ylabel("spread over patterns (std)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    return _save(fig, path)


def plot_day_by_day(table: pd.DataFrame, path: Path, title: str, strategies: Sequence[str], level: float) -> Path:
    """Deviation from perfect prediction, per day, at one error level (the paper's Figs. 8, 11):
    mean over patterns with the range as error bars; the band is the acceptable region."""
    fig, (a1, a2) = _figure(9.0, 6.0, nrows=2)
    dates = sorted(table["date"].unique())
    x = np.arange(len(dates))
    width = 0.8 / max(len(strategies), 1)
    for i, strat in enumerate(strategies):
        t = table[table["strategy"] == strat]
        ref = t[t["error_pct"] == 0].set_index("date")
        hi = t[t["error_pct"] == level]
        for ax, col in ((a1, ENERGY), (a2, DISC)):
            mean, lo, up = [], [], []
            for d in dates:
                dev = hi[hi["date"] == d][col] - (ref[col].get(d, np.nan))
                mean.append(dev.mean() if len(dev) else np.nan)
                lo.append(dev.mean() - dev.min() if len(dev) else 0.0)
                up.append(dev.max() - dev.mean() if len(dev) else 0.0)
            ax.errorbar(x + (i - (len(strategies) - 1) / 2) * width, mean, yerr=[lo, up], fmt="o", capsize=2,
                        label=strat)
    a1.axhspan(-ENERGY_TOL_KWH, ENERGY_TOL_KWH, color="green", alpha=0.08)
    a2.axhspan(-DISC_TOL_PP, DISC_TOL_PP, color="green", alpha=0.08)
    a1.set_ylabel("energy − perfect [kWh]")
    a2.set_ylabel("D% − perfect [pp]")
    a2.set_xticks(x, dates, rotation=60, fontsize=7)
    a1.set_title(title, fontsize=10)
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    return _save(fig, path)
