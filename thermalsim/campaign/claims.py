"""The paper's claims (DESIGN.md §6) evaluated on campaign results, reported honestly.

Input: the ``results.csv`` of a winter and a summer campaign. Each claim gets the paper's
statement, our numbers and a verdict: "agrees", "disagrees" or "not tested" (when the
campaign lacks the strategies or levels it needs). Nothing here is tuned to agree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from thermalsim.campaign.analysis import ENERGY, DISC, robustness_table, strategy_names


@dataclass(frozen=True)
class Claim:
    number: int
    paper: str
    ours: str
    verdict: str


def _perfect(t: pd.DataFrame) -> pd.DataFrame:
    t = t.assign(strategy=strategy_names(t))
    return t[t["error_pct"] == 0].groupby("strategy")[[ENERGY, DISC]].mean()


def _find(strats, *cands):
    for c in cands:
        if c in strats:
            return c
    return None


def evaluate_claims(winter: pd.DataFrame, summer: pd.DataFrame) -> list[Claim]:
    out: list[Claim] = []
    pw, ps = _perfect(winter), _perfect(summer)
    common = sorted(set(pw.index) & set(ps.index))
    if common:
        rows = [f"{s}: winter {pw.loc[s, ENERGY]:.1f} vs summer {ps.loc[s, ENERGY]:.1f} kWh" for s in common]
        ok = all(pw.loc[s, ENERGY] > ps.loc[s, ENERGY] for s in common)
        out.append(Claim(1, "All strategies use more energy in winter than in summer.", "; ".join(rows),
                         "agrees" if ok else "disagrees"))
    else:
        out.append(Claim(1, "All strategies use more energy in winter than in summer.", "-", "not tested"))

    for season, p in (("winter", pw), ("summer", ps)):
        s = list(p.index)
        sch, rea = _find(s, "schedule"), _find(s, "reactive", "reactive+spot")
        ns, sa = _find(s, "mpc-ns"), _find(s, "mpc-sa+spot", "mpc-sa")
        if not all((sch, rea, ns, sa)):
            out.append(Claim(2, f"({season}) perfect prediction: schedule worst; reactive about the same or "
                             "marginally better; NS and SA much better; SA beats NS.", "-", "not tested"))
            continue
        desc = "; ".join(f"{k} {p.loc[k, ENERGY]:.1f} kWh / {p.loc[k, DISC]:.1f} %" for k in (sch, rea, ns, sa))
        sched_worst = p.loc[sch, ENERGY] >= p[ENERGY].max() - 1e-9 and p.loc[sch, DISC] >= 5
        mpc_better = all(p.loc[m, ENERGY] < p.loc[sch, ENERGY] and p.loc[m, DISC] < p.loc[sch, DISC] for m in (ns, sa))
        sa_beats = p.loc[sa, ENERGY] <= p.loc[ns, ENERGY] and p.loc[sa, DISC] <= p.loc[ns, DISC] + 1.0
        parts = [f"schedule highest energy with notable discomfort: {'yes' if sched_worst else 'no'}",
                 f"NS and SA better than schedule in both: {'yes' if mpc_better else 'no'}",
                 f"SA <= NS energy at comparable comfort: {'yes' if sa_beats else 'no'}"]
        verdict = "agrees" if (sched_worst and mpc_better and sa_beats) else (
            "partly" if (mpc_better or sa_beats) else "disagrees")
        out.append(Claim(2, f"({season}) perfect prediction: schedule worst (high energy, notable discomfort); "
                         "reactive about the same or marginally better; NS and SA much better; SA beats NS.",
                         desc + " — " + "; ".join(parts), verdict))

    for season, t in (("winter", winter), ("summer", summer)):
        rob = robustness_table(t)
        if rob.empty:
            out.append(Claim(3, f"({season}) 5 % -> 20 %: NS robustness collapses (60 -> 0 %), SA stays high "
                             "(100 -> 93 %).", "-", "not tested"))
            continue
        r = rob.set_index(["strategy", "error_pct"])
        ns, sa = "mpc-ns", _find(set(rob["strategy"]), "mpc-sa+spot", "mpc-sa")
        levels = sorted(rob["error_pct"].unique())
        lo, hi = levels[0], levels[-1]
        if (ns, lo) in r.index and (sa, hi) in r.index and (ns, hi) in r.index and (sa, lo) in r.index:
            ns_lo, ns_hi = r.loc[(ns, lo), "robust_mean_pct"], r.loc[(ns, hi), "robust_mean_pct"]
            sa_lo, sa_hi = r.loc[(sa, lo), "robust_mean_pct"], r.loc[(sa, hi), "robust_mean_pct"]
            ours = f"NS {ns_lo:.0f} -> {ns_hi:.0f} %, SA {sa_lo:.0f} -> {sa_hi:.0f} % ({lo:g} -> {hi:g} % error)"
            ok = ns_hi < ns_lo and sa_hi > ns_hi
            out.append(Claim(3, f"({season}) 5 % -> 20 %: NS robustness collapses (60 -> 0 %), SA stays high "
                             "(100 -> 93 %).", ours, "agrees" if ok else "disagrees"))
            ins_ns, ins_sa = r.loc[(ns, hi), "inside_pct"], r.loc[(sa, hi), "inside_pct"]
            sd_ns, sd_sa = r.loc[(ns, hi), "robust_std_pct"], r.loc[(sa, hi), "robust_std_pct"]
            spread_known = np.isfinite(sd_ns) and np.isfinite(sd_sa)
            if spread_known:
                verdict = "agrees" if (ins_sa > ins_ns and sd_sa <= sd_ns) else "disagrees"
            else:   # one day: no spread over days; judge the acceptable-region share only
                verdict = "partly (one day: no spread)" if ins_sa > ins_ns else "disagrees"
            out.append(Claim(4, f"({season}) at 20 %: SA spread sigma ~5 % vs NS ~16 %; SA in the acceptable region "
                             "95 % of the time vs 83 % for NS.",
                             f"at {hi:g} %: robustness std over days NS {sd_ns:.1f}, SA {sd_sa:.1f}; inside NS "
                             f"{ins_ns:.0f} %, SA {ins_sa:.0f} %", verdict))
        else:
            out.append(Claim(3, f"({season}) NS vs SA robustness", "-", "not tested"))

    def sa_disc(t: pd.DataFrame) -> float:
        t = t.assign(strategy=strategy_names(t))
        hi = t["error_pct"].max()
        g = t[(t["strategy"].isin(["mpc-sa+spot", "mpc-sa"])) & (t["error_pct"] == hi)]
        return float(g[DISC].mean()) if len(g) else float("nan")

    dw, ds = sa_disc(winter), sa_disc(summer)
    if np.isfinite(dw) and np.isfinite(ds):
        out.append(Claim(5, "The fan (summer) mitigates better than the heater (winter): about 20 % less discomfort.",
                         f"SA discomfort at the highest error level: summer {ds:.1f} %, winter {dw:.1f} %",
                         "agrees" if ds < dw else "disagrees"))
    else:
        out.append(Claim(5, "Fan mitigates better than heater.", "-", "not tested"))

    for season, t in (("winter", winter), ("summer", summer)):
        tt = t.assign(strategy=strategy_names(t))
        hi = tt["error_pct"].max()
        ns = tt[(tt["strategy"] == "mpc-ns") & (tt["error_pct"] == hi)]
        sch = tt[(tt["strategy"] == "schedule") & (tt["error_pct"] == 0)]
        if len(ns) and len(sch):
            # worse = less comfortable, or more energy without being clearly more comfortable
            d_ns, d_sch = ns[DISC].mean(), sch[DISC].mean()
            worse = d_ns > d_sch or (ns[ENERGY].mean() > sch[ENERGY].mean() and d_ns >= d_sch - 5.0)
            out.append(Claim(6, f"({season}) at high error, MPC without SPOT can do worse than the static schedule.",
                             f"NS at {hi:g} %: {ns[ENERGY].mean():.1f} kWh / {ns[DISC].mean():.1f} %; schedule "
                             f"{sch[ENERGY].mean():.1f} kWh / {sch[DISC].mean():.1f} %",
                             "agrees" if worse else "disagrees"))
    return out


def claims_markdown(claims: list[Claim]) -> str:
    lines = ["| # | paper | ThermalSim | verdict |", "|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.number} | {c.paper} | {c.ours} | {c.verdict} |")
    return "\n".join(lines) + "\n"
