"""Campaign results: robustness (Eq. 14) per strategy and error level, and the paper's figures.

For each (date, strategy) the 0 % run is the reference; the runs at error e are compared with
it: robust = share within ±20 kWh AND ±5 pp (thermalsim.metrics.robustness_summary). Per
(strategy, e) we report the mean over days of robust %, its standard deviation over days,
the share of all erroneous runs in the acceptable region, and the spreads of energy and
discomfort. A strategy is a controller with or without SPOT (e.g. "mpc-sa+spot").
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from thermalsim.metrics.kpis import robustness_summary  # noqa: E402

ENERGY, DISC = "ener_tot_kwh", "disc_pct_pooled"


def strategy_names(table: pd.DataFrame) -> pd.Series:
    return table["controller"] + np.where(table["spot"].astype(bool), "+spot", "")


def robustness_table(table: pd.DataFrame, *, energy_tol_kwh: float = 20.0, discomfort_tol_pp: float = 5.0) -> pd.DataFrame:
    t = table.assign(strategy=strategy_names(table))
    per_day = []
    for (date, strat), g in t.groupby(["date", "strategy"]):
        ref = g[g["error_pct"] == 0]
        if ref.empty:
            continue
        e_ref, d_ref = float(ref[ENERGY].iloc[0]), float(ref[DISC].iloc[0])
        for e, ge in g[g["error_pct"] > 0].groupby("error_pct"):
            s = robustness_summary(ge[ENERGY], ge[DISC], e_ref, d_ref, energy_tol_kwh, discomfort_tol_pp)
            inside = ((ge[ENERGY] - e_ref).abs() <= energy_tol_kwh) & ((ge[DISC] - d_ref).abs() <= discomfort_tol_pp)
            per_day.append({"date": date, "strategy": strat, "error_pct": e, **s, "n_inside": int(inside.sum())})
    pd_ = pd.DataFrame(per_day)
    if pd_.empty:
        return pd_
    out = pd_.groupby(["strategy", "error_pct"]).agg(
        n_days=("date", "nunique"), robust_mean_pct=("robust_pct", "mean"),
        robust_std_pct=("robust_pct", lambda x: float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")),
        n_runs=("n_runs", "sum"), n_inside=("n_inside", "sum"),
        ener_std_kwh=("ener_std_kwh", "mean"), disc_std_pp=("disc_std_pp", "mean"),
    ).reset_index()
    out["inside_pct"] = 100.0 * out["n_inside"] / out["n_runs"]
    return out


def perfect_prediction_table(table: pd.DataFrame) -> pd.DataFrame:
    t = table[table["error_pct"] == 0].assign(strategy=lambda d: strategy_names(d))
    return t.groupby("strategy").agg(n_days=("date", "nunique"), energy_mean_kwh=(ENERGY, "mean"),
                                     disc_mean_pct=(DISC, "mean"), disc_tol001_mean_pct=("disc_pct_pooled_tol001", "mean")
                                     ).reset_index()


def plot_campaign(table: pd.DataFrame, rob: pd.DataFrame, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    t = table.assign(strategy=strategy_names(table))
    perfect = t[t["error_pct"] == 0]
    if not perfect.empty:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for strat, g in perfect.groupby("strategy"):
            ax.scatter(g[ENERGY], g[DISC], label=strat, alpha=0.8)
        ax.set_xlabel("energy per day [kWh]")
        ax.set_ylabel("discomfort D% [% of occupied samples]")
        ax.set_title("Perfect prediction: energy vs discomfort (one point per day)")
        ax.grid(alpha=0.3)
        ax.legend()
        p = out_dir / "energy_discomfort_perfect.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if not rob.empty:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for strat, g in rob.groupby("strategy"):
            ax.errorbar(g["error_pct"], g["robust_mean_pct"], yerr=g["robust_std_pct"].fillna(0), marker="o",
                        capsize=3, label=strat)
        ax.set_xlabel("occupancy prediction error [%]")
        ax.set_ylabel("robustness [% of runs within ±20 kWh and ±5 pp]")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title("Robustness vs error level (mean ± std over days)")
        p = out_dir / "robustness_vs_error.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    worst = t["error_pct"].max()
    if worst > 0:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        hi = t[t["error_pct"] == worst]
        dates = sorted(t["date"].unique())
        for strat, g in hi.groupby("strategy"):
            ref = perfect[perfect["strategy"] == strat].set_index("date")
            dev_e = [g[g["date"] == d][ENERGY] - ref[ENERGY].get(d, np.nan) for d in dates]
            dev_d = [g[g["date"] == d][DISC] - ref[DISC].get(d, np.nan) for d in dates]
            x = np.arange(len(dates))
            axes[0].plot(x, [np.nanmean(v) if len(v) else np.nan for v in dev_e], marker="o", label=strat)
            axes[1].plot(x, [np.nanmean(v) if len(v) else np.nan for v in dev_d], marker="o", label=strat)
        axes[0].axhspan(-20, 20, color="green", alpha=0.08)
        axes[1].axhspan(-5, 5, color="green", alpha=0.08)
        axes[0].set_ylabel("energy − perfect [kWh]")
        axes[1].set_ylabel("D% − perfect [pp]")
        axes[1].set_xticks(np.arange(len(dates)), dates, rotation=60, fontsize=7)
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"Day by day at {worst:g} % error (mean over patterns; band = acceptable region)")
        for a in axes:
            a.grid(alpha=0.3)
        p = out_dir / f"day_by_day_{worst:g}pct.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
