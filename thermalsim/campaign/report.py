"""``thermalsim report <folder>``: the reproduction report as one HTML page, offline.

The page (``index.html``) sits beside its PNG figures and CSV tables and links only to them,
so a browser opens it without a network. It shows, per season: energy vs discomfort at
perfect prediction (the paper's Figs. 6 and 9), robustness and spread vs error level for NS
and SA (Figs. 7 and 10), day by day at the highest error level (Figs. 8 and 11); the
perfect-prediction and robustness tables; what the campaign cost (runs simulated vs shared,
CPU per run by strategy, disk); and the claims table (thermalsim.campaign.claims).
Every number on the page is computed from the campaign folders' ``results.csv`` (which
``thermalsim sweep`` builds from the runs' ``kpis.json``).
"""
from __future__ import annotations

import datetime as dt
import html
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from thermalsim.campaign.analysis import (
    per_day_robustness, perfect_prediction_table, plot_day_by_day, plot_energy_discomfort, plot_robustness,
    robustness_table,
)
from thermalsim.campaign.claims import Claim, claim2, claim3_4, claim6, evaluate_claims
from thermalsim.outputs import atomic_path, ensure_dir, write_text

log = logging.getLogger(__name__)

__all__ = ["find_campaigns", "load_campaign_results", "write_report", "cost_table"]


def find_campaigns(folder: Path) -> list[Path]:
    """The campaign folders in ``folder``: itself if it holds results.csv, else its sub-folders that do."""
    folder = Path(folder)
    if (folder / "results.csv").exists():
        return [folder]
    found = sorted(p.parent for p in folder.glob("*/results.csv"))
    if not found:
        raise ValueError(f"{folder}: no results.csv here or in a sub-folder (run `thermalsim sweep` first)")
    return found


def load_campaign_results(folder: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    """(results table, manifest) of one campaign folder."""
    p = folder / "results.csv"
    try:
        table = pd.read_csv(p, keep_default_na=True, dtype={"shared_from": str})
    except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: cannot read the results table ({exc})") from None
    table["shared_from"] = table.get("shared_from", pd.Series("", index=table.index)).fillna("")
    manifest: dict[str, Any] = {}
    try:
        manifest = json.loads((folder / "campaign.json").read_text())
    except (OSError, json.JSONDecodeError):
        log.warning("%s: no readable campaign.json; the season is taken from the dates", folder)
    if "season" not in manifest or not manifest["season"]:
        months = pd.to_datetime(table["date"]).dt.month
        manifest["season"] = "summer" if months.between(5, 9).mean() > 0.5 else "winter"
    for col in ("strategy", "date", "error_pct", "ener_tot_kwh", "disc_pct_pooled"):
        if col not in table:
            raise ValueError(f"{p}: column {col!r} is missing; not a results table of `thermalsim sweep`")
    return table, manifest


def cost_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per strategy: rows, simulated and shared runs, mean CPU and wall per simulated run, disk."""
    t = table.assign(simulated=table["shared_from"] == "")
    sim = t[t["simulated"]]
    out = t.groupby("strategy").agg(rows=("key", "count"), simulated=("simulated", "sum")).reset_index()
    out["shared"] = out["rows"] - out["simulated"]
    for col, name in (("cpu_total_s", "cpu_per_run_s"), ("cpu_sim_s", "cpu_sim_per_run_s"),
                      ("cpu_kpi_s", "cpu_kpi_per_run_s"), ("wall_s", "wall_per_run_s"), ("disk_bytes", "disk_per_run_mb")):
        if col in sim:
            m = sim.groupby("strategy")[col].mean()
            out[name] = out["strategy"].map(m) / (1e6 if col == "disk_bytes" else 1.0)
    return out


def _table_html(frame: pd.DataFrame, floatfmt: str = "{:.2f}") -> str:
    if frame.empty:
        return "<p><em>(empty)</em></p>"
    def cell(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return "" if not np.isfinite(v) else floatfmt.format(v)
        return html.escape(str(v))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>" for row in frame.itertuples(index=False))
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _claims_html(claims: list[Claim]) -> str:
    colors = {"agrees": "#d8f0d8", "partly": "#fff2c6", "differs": "#f8d4d4", "not tested": "#eeeeee"}
    rows = []
    for c in claims:
        rows.append(f"<tr style='background:{colors.get(c.verdict, '#fff')}'><td>{c.number}</td>"
                    f"<td>{html.escape(c.paper)}</td><td>{html.escape(c.ours)}</td><td><b>{html.escape(c.verdict)}"
                    f"</b></td><td>{html.escape(c.mechanism)}</td></tr>")
    return ("<table class='claims'><thead><tr><th>#</th><th>the paper (section)</th><th>ThermalSim: measured, "
            "[95 % bootstrap interval over days]</th><th>verdict</th><th>what makes it differ (measured)</th></tr>"
            "</thead><tbody>" + "".join(rows) + "</tbody></table>")


def _csv(frame: pd.DataFrame, path: Path) -> Path:
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)
    return path


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;line-height:1.4}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:3px 6px;
vertical-align:top}th{background:#f0f0f0}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}
.claims td:nth-child(2),.claims td:nth-child(3),.claims td:nth-child(5){max-width:380px}code{background:#f4f4f4}"""


def write_report(campaign_dirs: list[Path], out_dir: Path, *, n_boot: int = 2000) -> Path:
    """Write index.html (+ PNG + CSV) for the campaigns; returns the index path."""
    out = ensure_dir(out_dir)
    seasons: dict[str, list[pd.DataFrame]] = {}
    manifests: list[tuple[Path, dict[str, Any]]] = []
    for d in campaign_dirs:
        table, manifest = load_campaign_results(Path(d))
        seasons.setdefault(manifest["season"], []).append(table.assign(campaign=manifest.get("name", Path(d).name)))
        manifests.append((Path(d), manifest))
    tables = {s: pd.concat(ts, ignore_index=True) for s, ts in seasons.items()}
    for season, t in tables.items():
        dup = t[t.duplicated(["date", "strategy", "error_pct", "pattern", "weather_uncertainty"]
                             if "weather_uncertainty" in t else ["date", "strategy", "error_pct", "pattern"],
                             keep=False)]
        if not dup.empty:
            raise ValueError(f"{season}: campaigns {sorted(set(dup['campaign']))} both hold run {dup['key'].iloc[0]!r}; "
                             "report them separately (one campaign per season and date)")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>ThermalSim reproduction report</title>"
             f"<style>{_CSS}</style></head><body>",
             "<h1>ThermalSim: the paper's campaign, measured</h1>",
             "<p>Reproduction of Jain, Kalaimani, Keshav, Rosenberg, <i>Using personal environmental comfort systems to "
             "mitigate the impact of occupancy prediction errors on HVAC performance</i>, Energy Informatics 1:60 "
             f"(2018). Generated {html.escape(dt.datetime.now().strftime('%Y-%m-%d %H:%M'))} from: "
             + ", ".join(f"<code>{html.escape(str(d))}</code>" for d, _ in manifests) + ".</p>"]

    # claims
    if "winter" in tables and "summer" in tables:
        claims = evaluate_claims(tables["winter"], tables["summer"], n_boot=n_boot)
    else:
        claims = []
        for season, t in tables.items():
            claims += [claim2(t, season, n_boot), *claim3_4(t, season, n_boot), claim6(t, season)]
        parts.append("<p><b>Only one season is present:</b> claims 1 and 5 compare seasons and are not tested.</p>")
    _csv(pd.DataFrame([c.__dict__ for c in claims]), out / "claims.csv")
    parts += ["<h2>Claims</h2>",
              "<p>Verdicts follow criteria fixed in <code>thermalsim/campaign/claims.py</code> from the wording of each "
              "claim (e.g. claim 3: NS 'collapses' = loses at least 30 points from the lowest to the highest error "
              "level; SA 'stays high' = at least 80 %). Intervals resample whole days (percentile bootstrap, "
              f"{n_boot} resamples, seeded). Claim 2 and 6 compare against <code>schedule-setback</code>, which holds "
              "the same room limits as the MPC; the paper's <code>schedule</code> is shown beside it and marked when "
              "it violates those limits. <a href='claims.csv'>claims.csv</a></p>", _claims_html(claims)]

    for season, t in sorted(tables.items(), reverse=True):
        perfect = perfect_prediction_table(t)
        rob = robustness_table(t)
        per_day = per_day_robustness(t)
        costs = cost_table(t)
        for name, frame in (("perfect_prediction", perfect), ("robustness", rob), ("robustness_per_day", per_day),
                            ("costs", costs)):
            _csv(frame, out / f"{season}_{name}.csv")
        flagged = [s for s in perfect["strategy"] if "lim_viol_mean_kh" in perfect
                   and float(perfect.loc[perfect["strategy"] == s, "lim_viol_mean_kh"].iloc[0]) > 0.05]
        mpcs = [s for s in ("mpc-ns", "mpc-sa", "mpc-ns-nominal", "mpc-sa-nominal") if s in set(t["strategy"])]
        levels = sorted(e for e in t["error_pct"].unique() if e > 0)
        figs = [plot_energy_discomfort(t, out / f"{season}_energy_discomfort.png",
                                       f"{season}: energy vs discomfort at perfect prediction (one point per day)",
                                       flagged)]
        if not rob.empty and mpcs:
            figs.append(plot_robustness(rob, out / f"{season}_robustness.png",
                                        f"{season}: robustness (mean ± std over days) and spread vs error", mpcs))
        if levels and mpcs:
            figs.append(plot_day_by_day(t, out / f"{season}_day_by_day.png",
                                        f"{season}: day by day at {levels[-1]:g} % error (mean and range over patterns; "
                                        "band = acceptable region)", mpcs, levels[-1]))
        n_sim = int((t["shared_from"] == "").sum())
        parts += [f"<h2>{html.escape(season.capitalize())}</h2>",
                  f"<p>{t['date'].nunique()} day(s), {len(t)} rows: {n_sim} simulated, {len(t) - n_sim} shared "
                  "(a strategy that reads no occupancy forecast cannot depend on the error level or pattern: one "
                  "run per date, shared by its rows).</p>"]
        if flagged:
            note = ("<p><b>Marked as violating the room limits</b> (18..28 °C, any region, always; "
                    "<code>lim_viol_kh</code> &gt; 0.05 K·h per room) at perfect prediction: "
                    f"{', '.join(html.escape(s) for s in flagged)}. The MPC must respect those limits, so a strategy "
                    "that leaves them is not an energy baseline for it.")
            if "schedule-setback" in flagged:
                note += (" The set-back baseline itself leaves them: it holds the limits only outside 09-18 h; by day "
                         "it runs the paper's fixed supply temperature and flows. Its energy is therefore a lower "
                         "bound for a limit-respecting schedule.")
            parts.append(note + "</p>")
        parts += [f"<img src='{f.name}' alt='{html.escape(f.stem)}'>" for f in figs]
        parts += [f"<h3>Perfect prediction</h3><p><a href='{season}_perfect_prediction.csv'>CSV</a></p>",
                  _table_html(perfect),
                  f"<h3>Robustness (Eq. 14)</h3><p><a href='{season}_robustness.csv'>CSV</a>, per day: "
                  f"<a href='{season}_robustness_per_day.csv'>CSV</a>. <code>shared</code> = every row of that "
                  "strategy and level is the shared reference run (trivially 100 %).</p>",
                  _table_html(rob),
                  f"<h3>Cost</h3><p>CPU per simulated run: process time of the worker, measured on the machine that "
                  "ran it. <code>cpu_sim</code> includes the streaming KPIs (they run during the simulation); "
                  "<code>cpu_kpi</code> is what follows it (final reduction, kpis.json, plots if asked). "
                  f"<a href='{season}_costs.csv'>CSV</a></p>",
                  _table_html(costs)]
    parts.append("</body></html>")
    index = out / "index.html"
    write_text(index, "\n".join(parts))
    return index
