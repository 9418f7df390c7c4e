"""The paper's claims evaluated on campaign results, reported honestly.

Each claim of Jain et al. (2018) gets its statement (with the paper's section), our measured
value with a 95 % bootstrap interval over days (thermalsim.campaign.analysis.bootstrap_ci),
and a verdict: "agrees", "partly", "differs" or "not tested" (when the campaigns lack the
strategies or levels it needs). The criteria are fixed here, before looking at any result,
from the wording of the claim; nothing is tuned to agree.

Where a claim is not fully reproduced, ``mechanism`` says what measurably contributes: the
comfort bound and margins of our MPC (the same claim evaluated on the nominal MPC variant,
when the campaign ran it), the robustness metric (which of its two limits the runs failed,
the energy limit against the day's energy, the 0.01 K discomfort tolerance).

Strategy names: ``schedule`` (the paper's §3.1), ``schedule-setback`` (the fair baseline that
holds the same room limits as the MPC), ``reactive``, ``mpc-ns``, ``mpc-sa`` (with SPOT), and
the nominal variants ``mpc-ns-nominal``, ``mpc-sa-nominal``.
"""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np
import pandas as pd

from thermalsim.campaign.analysis import (
    DISC, DISC_TOL_PP, ENERGY, ENERGY_TOL_KWH, bootstrap_ci, per_day_means, per_day_robustness,
)

NS, SA = "mpc-ns", "mpc-sa"


@dataclass(frozen=True)
class Claim:
    number: int
    season: str               # "winter", "summer" or "both"
    paper: str                # the claim and where the paper makes it
    ours: str                 # measured value(s) with 95 % intervals over days
    verdict: str              # agrees | partly | differs | not tested
    mechanism: str = ""       # what measurably makes it differ (empty when it agrees)


def _ci(est: float, lo: float, hi: float, unit: str = "", fmt: str = ".1f") -> str:
    if not np.isfinite(est):
        return "n/a"
    s = f"{est:{fmt}}{unit}"
    if np.isfinite(lo) and np.isfinite(hi):
        s += f" [{lo:{fmt}}, {hi:{fmt}}]"
    else:
        s += " [one day: no interval]"
    return s


def _mean_ci(t: pd.DataFrame, col: str, strategy: str, level: float, n_boot: int) -> tuple[float, float, float]:
    """Mean over days of the day's mean of ``col``, with its bootstrap interval."""
    return bootstrap_ci(per_day_means(t, strategy, level, col), value=col, n_boot=n_boot)


def _has(t: pd.DataFrame, *strategies: str) -> bool:
    return all(s in set(t["strategy"]) for s in strategies)


def _levels(t: pd.DataFrame) -> list[float]:
    return sorted(float(e) for e in t["error_pct"].unique() if e > 0)


def claim1(winter: pd.DataFrame, summer: pd.DataFrame, n_boot: int) -> Claim:
    paper = "All strategies use more energy in winter than in summer (§5 Insights; §6 Discussion)."
    common = sorted(set(winter["strategy"]) & set(summer["strategy"]))
    if not common:
        return Claim(1, "both", paper, "-", "not tested")
    parts, signs = [], []
    for s in common:
        w = _mean_ci(winter, ENERGY, s, 0.0, n_boot)
        su = _mean_ci(summer, ENERGY, s, 0.0, n_boot)
        parts.append(f"{s}: winter {_ci(*w, ' kWh')} vs summer {_ci(*su, ' kWh')}")
        separated = np.isfinite(w[1]) and np.isfinite(su[2]) and w[1] > su[2]
        signs.append(2 if separated else (1 if w[0] > su[0] else 0))
    verdict = "agrees" if all(x >= 1 for x in signs) else ("partly" if any(x >= 1 for x in signs) else "differs")
    mech = "" if verdict == "agrees" else ("strategies using less in winter: "
                                           + ", ".join(s for s, x in zip(common, signs) if x == 0))
    return Claim(1, "both", paper, "; ".join(parts), verdict, mech)


def claim2(t: pd.DataFrame, season: str, n_boot: int) -> Claim:
    paper = (f"({season}) Perfect prediction: schedule worst (top right: high energy, notable discomfort); reactive "
             "about the same or marginally better; NS and SA much better in both; SA beats NS (§5 User Experience). "
             "Baseline: schedule-setback (holds the same room limits as the MPC).")
    base = "schedule-setback" if _has(t, "schedule-setback") else ("schedule" if _has(t, "schedule") else None)
    if base is None or not _has(t, NS, SA):
        return Claim(2, season, paper, "-", "not tested")
    m = {s: (_mean_ci(t, ENERGY, s, 0.0, n_boot), _mean_ci(t, DISC, s, 0.0, n_boot))
         for s in [base, "schedule", "reactive", NS, SA] if _has(t, s)}
    e = {s: v[0][0] for s, v in m.items()}
    d = {s: v[1][0] for s, v in m.items()}
    lim = t[t["error_pct"] == 0].groupby("strategy")["lim_viol_kh"].mean() if "lim_viol_kh" in t else pd.Series()
    desc = "; ".join(f"{s} {_ci(*v[0], ' kWh')} / {_ci(*v[1], ' %')}"
                     + (" (VIOLATES the room limits: %.1f K h/room)" % lim[s] if s in lim and lim[s] > 0.05 else "")
                     for s, v in m.items())
    tests = {
        f"{base} highest energy with notable (>= 5 %) discomfort": e[base] >= max(e.values()) - 1e-9 and d[base] >= 5,
        "NS and SA below the baseline in energy and discomfort": all(e[x] < e[base] and d[x] < d[base] for x in (NS, SA)),
        "SA <= NS energy at comparable comfort (+1 pp)": e[SA] <= e[NS] and d[SA] <= d[NS] + 1.0,
    }
    if "reactive" in e:
        tests["reactive about the same as or better than the baseline"] = (e["reactive"] <= e[base] * 1.1
                                                                            and d["reactive"] <= d[base] + 5)
    n_ok = sum(tests.values())
    verdict = "agrees" if n_ok == len(tests) else ("partly" if n_ok else "differs")
    ours = desc + " — " + "; ".join(f"{k}: {'yes' if v else 'no'}" for k, v in tests.items())
    mech = ""
    if verdict != "agrees":
        mech = "failed: " + "; ".join(k for k, v in tests.items() if not v)
    return Claim(2, season, paper, ours, verdict, mech)


def _robust_ci(per_day: pd.DataFrame, strategy: str, level: float, col: str, n_boot: int) -> tuple[float, float, float]:
    g = per_day[(per_day["strategy"] == strategy) & (per_day["error_pct"] == level)]
    if g.empty:
        return float("nan"), float("nan"), float("nan")
    return bootstrap_ci(g, value=col, n_boot=n_boot)


def _inside_ci(per_day: pd.DataFrame, strategy: str, level: float, n_boot: int) -> tuple[float, float, float]:
    g = per_day[(per_day["strategy"] == strategy) & (per_day["error_pct"] == level)]
    if g.empty:
        return float("nan"), float("nan"), float("nan")
    return bootstrap_ci(g, num="n_inside", den="n_runs", n_boot=n_boot)


def _claim3_verdict(ns_lo: float, ns_hi: float, sa_hi: float) -> tuple[str, bool, bool]:
    collapse = ns_lo - ns_hi >= 30.0          # "collapses": loses at least 30 points (paper: 60 -> 0)
    sa_high = sa_hi >= 80.0                    # "stays high": paper 93 %
    verdict = "agrees" if (collapse and sa_high) else ("partly" if (collapse or (sa_high and sa_hi > ns_hi)) else
                                                       "differs")
    return verdict, collapse, sa_high


def _metric_mechanism(t: pd.DataFrame, per_day: pd.DataFrame, ns: str, level: float) -> str:
    g = per_day[(per_day["strategy"] == ns) & (per_day["error_pct"] == level)]
    e0 = t[(t["strategy"] == ns) & (t["error_pct"] == 0)][ENERGY].mean()
    parts = []
    if len(g):
        parts.append(f"metric: of {int(g['n_runs'].sum())} {ns} runs at {level:g} %, {int(g['n_out_energy'].sum())} "
                     f"failed the ±{ENERGY_TOL_KWH:g} kWh limit and {int(g['n_out_comfort'].sum())} the "
                     f"±{DISC_TOL_PP:g} pp limit; the energy limit is {100 * ENERGY_TOL_KWH / e0:.0f} % of the "
                     f"strategy's mean daily energy ({e0:.1f} kWh)")
    if "disc_pct_pooled_tol001" in t:
        alt = per_day_robustness(t, disc_key="disc_pct_pooled_tol001")
        a = alt[(alt["strategy"] == ns) & (alt["error_pct"] == level)]
        if len(a):
            parts.append(f"with the 0.01 K discomfort tolerance {ns} robust = {a['robust_pct'].mean():.0f} %")
    return "; ".join(parts)


def claim3_4(t: pd.DataFrame, season: str, n_boot: int) -> list[Claim]:
    p3 = (f"({season}) From 5 % to 20 % error NS robustness collapses (example 60 % -> 0 %) while SA stays high "
          "(100 % -> 93 %) (§4.4 Robustness, Fig. 4; §5 Error Analysis, Figs. 7, 10).")
    p4 = (f"({season}) At 20 %: SA spread sigma ~5 % vs NS ~16 %; SA inside the acceptable region 95 % of the time "
          "vs 83 % for NS (§5 Error Analysis; §6).")
    levels = _levels(t)
    if not _has(t, NS, SA) or len(levels) < 2:
        return [Claim(3, season, p3, "-", "not tested"), Claim(4, season, p4, "-", "not tested")]
    lo, hi = levels[0], levels[-1]
    per_day = per_day_robustness(t)
    ns_lo, ns_hi = _robust_ci(per_day, NS, lo, "robust_pct", n_boot), _robust_ci(per_day, NS, hi, "robust_pct", n_boot)
    sa_lo, sa_hi = _robust_ci(per_day, SA, lo, "robust_pct", n_boot), _robust_ci(per_day, SA, hi, "robust_pct", n_boot)
    ours3 = (f"NS {_ci(*ns_lo, ' %', '.0f')} -> {_ci(*ns_hi, ' %', '.0f')}; SA {_ci(*sa_lo, ' %', '.0f')} -> "
             f"{_ci(*sa_hi, ' %', '.0f')} ({lo:g} -> {hi:g} % error)")
    v3, collapse, sa_high = _claim3_verdict(ns_lo[0], ns_hi[0], sa_hi[0])
    mech3 = ""
    if v3 != "agrees":
        bits = []
        if not collapse:
            bits.append(_metric_mechanism(t, per_day, NS, hi))
            nominal = NS + "-nominal"
            if _has(t, nominal):
                n_lo = _robust_ci(per_day, nominal, lo, "robust_pct", n_boot)[0]
                n_hi = _robust_ci(per_day, nominal, hi, "robust_pct", n_boot)[0]
                vn = _claim3_verdict(n_lo, n_hi, sa_hi[0])[0]
                bits.append(f"bounds: the nominal NS (paper's comfort bound, no margins) goes {n_lo:.0f} -> "
                            f"{n_hi:.0f} %: claim 3 with it {vn}")
            else:
                bits.append("bounds: not measured (the campaign has no mpc-ns-nominal)")
        if not sa_high:
            bits.append(_metric_mechanism(t, per_day, SA, hi))
        mech3 = "; ".join(b for b in bits if b)
    c3 = Claim(3, season, p3, ours3, v3, mech3)

    g_ns = per_day[(per_day["strategy"] == NS) & (per_day["error_pct"] == hi)]["robust_pct"]
    g_sa = per_day[(per_day["strategy"] == SA) & (per_day["error_pct"] == hi)]["robust_pct"]
    sd_ns = float(np.std(g_ns, ddof=1)) if len(g_ns) > 1 else float("nan")
    sd_sa = float(np.std(g_sa, ddof=1)) if len(g_sa) > 1 else float("nan")
    in_ns, in_sa = _inside_ci(per_day, NS, hi, n_boot), _inside_ci(per_day, SA, hi, n_boot)
    ours4 = (f"at {hi:g} %: robustness std over days NS {sd_ns:.1f}, SA {sd_sa:.1f} pp; inside NS "
             f"{_ci(*in_ns, ' %', '.0f')}, SA {_ci(*in_sa, ' %', '.0f')}")
    spread_ok = np.isfinite(sd_ns) and np.isfinite(sd_sa) and sd_sa < sd_ns
    inside_ok = in_sa[0] > in_ns[0]
    if not (np.isfinite(sd_ns) and np.isfinite(sd_sa)):
        v4 = "partly" if inside_ok else "differs"
        mech4 = "one day: no spread over days" + ("" if inside_ok else "; " + _metric_mechanism(t, per_day, NS, hi))
    else:
        v4 = "agrees" if (spread_ok and inside_ok) else ("partly" if (spread_ok or inside_ok) else "differs")
        mech4 = "" if v4 == "agrees" else _metric_mechanism(t, per_day, NS, hi)
    return [c3, Claim(4, season, p4, ours4, v4, mech4)]


def claim5(winter: pd.DataFrame, summer: pd.DataFrame, n_boot: int) -> Claim:
    paper = ("The fan (summer) mitigates prediction errors better than the heater (winter): about 20 % less "
             "discomfort for SA (§5 Error Analysis; §6).")
    if not (_has(winter, SA) and _has(summer, SA)) or not _levels(winter) or not _levels(summer):
        return Claim(5, "both", paper, "-", "not tested")
    hw, hs = _levels(winter)[-1], _levels(summer)[-1]
    w = _mean_ci(winter, DISC, SA, hw, n_boot)
    s = _mean_ci(summer, DISC, SA, hs, n_boot)
    ours = f"SA discomfort at {hs:g} %: summer {_ci(*s, ' %')}, winter {_ci(*w, ' %')}"
    separated = np.isfinite(w[1]) and np.isfinite(s[2]) and s[2] < w[1]
    verdict = "agrees" if separated else ("partly" if s[0] < w[0] else "differs")
    mech = "" if verdict == "agrees" else ("the intervals overlap" if s[0] < w[0] else
                                           "SA is as comfortable or more in winter")
    return Claim(5, "both", paper, ours, verdict, mech)


def claim6(t: pd.DataFrame, season: str) -> Claim:
    paper = (f"({season}) At high error, MPC without SPOT can do worse than the static schedule (§6: NS typically "
             "fails to satisfy comfort; §5). Baseline: schedule-setback.")
    base = "schedule-setback" if _has(t, "schedule-setback") else ("schedule" if _has(t, "schedule") else None)
    levels = _levels(t)
    if base is None or not _has(t, NS) or not levels:
        return Claim(6, season, paper, "-", "not tested")
    hi = levels[-1]
    ns = t[(t["strategy"] == NS) & (t["error_pct"] == hi)]
    ref = t[(t["strategy"] == base) & (t["error_pct"] == 0)].set_index("date")
    worse = []
    for _, r in ns.iterrows():
        if r["date"] not in ref.index:
            continue
        e_b, d_b = ref.loc[r["date"], ENERGY], ref.loc[r["date"], DISC]
        worse.append(r[DISC] > d_b or (r[ENERGY] > e_b and r[DISC] >= d_b - DISC_TOL_PP))
    share = 100.0 * float(np.mean(worse)) if worse else float("nan")
    ours = (f"NS at {hi:g} %: {ns[ENERGY].mean():.1f} kWh / {ns[DISC].mean():.1f} %; {base} "
            f"{ref[ENERGY].mean():.1f} kWh / {ref[DISC].mean():.1f} %; NS worse than {base} on the same day in "
            f"{share:.0f} % of runs (more discomfort, or more energy without >= 5 pp less discomfort)")
    verdict = "agrees" if share >= 5.0 else ("partly" if share > 0 else "differs")
    mech = ""
    if verdict != "agrees":
        mech = (f"NS keeps comfort at {hi:g} % error (mean {ns[DISC].mean():.1f} %) where the baseline's "
                f"discomfort is {ref[DISC].mean():.1f} %")
        if _has(t, NS + "-nominal"):
            nn = t[(t["strategy"] == NS + "-nominal") & (t["error_pct"] == hi)]
            mech += f"; bounds: the nominal NS at {hi:g} %: {nn[ENERGY].mean():.1f} kWh / {nn[DISC].mean():.1f} %"
    return Claim(6, season, paper, ours, verdict, mech)


def evaluate_claims(winter: pd.DataFrame, summer: pd.DataFrame, *, n_boot: int = 2000) -> list[Claim]:
    """Every claim on a winter and a summer results table (one row per run, column ``strategy``)."""
    winter, summer = _with_strategy(winter), _with_strategy(summer)
    out = [claim1(winter, summer, n_boot)]
    for season, t in (("winter", winter), ("summer", summer)):
        out.append(claim2(t, season, n_boot))
    for season, t in (("winter", winter), ("summer", summer)):
        out.extend(claim3_4(t, season, n_boot))
    out.append(claim5(winter, summer, n_boot))
    for season, t in (("winter", winter), ("summer", summer)):
        out.append(claim6(t, season))
    return sorted(out, key=lambda c: (c.number, c.season != "winter"))


def _with_strategy(t: pd.DataFrame) -> pd.DataFrame:
    if "strategy" in t:
        return t
    # results of older campaigns: controller (+ SPOT) was the strategy
    name = t["controller"].where(~t["spot"].astype(bool) | (t["controller"] == "mpc-sa"), t["controller"] + "+spot")
    return t.assign(strategy=name)


def claims_markdown(claims: list[Claim]) -> str:
    lines = ["| # | paper | ThermalSim (95 % interval over days) | verdict | what makes it differ (measured) |",
             "|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.number} | {c.paper} | {c.ours} | {c.verdict} | {c.mechanism} |")
    return "\n".join(lines) + "\n"
