"""Why a campaign's robustness varies with the error level: the erroneous patterns' features
beside each run's discomfort increase (``thermalsim analyse-errors``).

Robustness (Eq. 14 of Jain et al. 2018) is decided per run against the same day's perfect
prediction. The error level says how many samples a prediction gets wrong, not which: this
module recomputes, for every erroneous run of a campaign folder, the predicted and actual
occupancy the run was given - from the run's own ``scenario.toml`` when the folder keeps it,
else from the campaign plan that ``campaign.json`` names (its ``plan_hash`` is checked) - and
describes each (day, room) prediction with :func:`thermalsim.occupancy.features.pattern_features`
(arrival delay, under-prediction, the first occupied hour, flips, the data set the predicted
string was drawn from). Nothing is simulated: the injector is deterministic in the scenario,
and the KPIs come from ``results.csv`` (per-room discomfort columns ``disc_pct_<room>``), so
it works with ``keep_mcap = "failed"`` or ``"none"``.

Besides the campaign's own patterns it describes **every** candidate the ±tolerance window
admits for the campaign's (day, room) actual strings - the distribution the injector draws
the 15 patterns from (docs/occupancy.md §6) - and gives, per pair of error levels, the
difference in robustness with bootstrap intervals over days and over days and patterns.
"""
from __future__ import annotations

import datetime as dt
import hashlib
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from thermalsim.campaign.analysis import DISC, DISC_TOL_PP, ENERGY, ENERGY_TOL_KWH
from thermalsim.campaign.plan import parse_run_key
from thermalsim.metrics.kpis import within_limits
from thermalsim.occupancy.features import FEATURE_UNITS, ZONE_FEATURE_UNITS, pattern_features, source_family, \
    zone_features
from thermalsim.occupancy.strings import SAMPLES_PER_DAY, TICK_S, forecast_10min
from thermalsim.outputs import atomic_path, ensure_dir, write_text

log = logging.getLogger(__name__)

#: features summarised per level (means) and related to the discomfort increase (correlations)
DRIVERS: tuple[str, ...] = ("arrival_delay_h", "first_hour_under_min", "under_pct", "over_pct", "longest_under_h",
                            "departure_early_h", "flips_predicted", "achieved_error_pct")
#: run-level features of the zones (thermalsim.occupancy.features.zone_features)
ZONE_DRIVERS: tuple[str, ...] = tuple(ZONE_FEATURE_UNITS)


class ErrorAnalysisError(ValueError):
    """A campaign folder the analysis cannot reconstruct (message names the file and why)."""


# ---------------------------------------------------------------------------------------------
# the folder: results.csv, or (a campaign still running) the finished run folders

def find_campaign_folders(folder: Path) -> list[Path]:
    """``folder`` itself if it is a campaign folder (results.csv, or campaign.json with runs/),
    else its sub-folders that are."""
    def is_campaign(p: Path) -> bool:
        return (p / "results.csv").is_file() or ((p / "campaign.json").is_file() and (p / "runs").is_dir())

    folder = Path(folder)
    if is_campaign(folder):
        return [folder]
    found = sorted(p for p in folder.iterdir() if p.is_dir() and is_campaign(p)) if folder.is_dir() else []
    if not found:
        raise ErrorAnalysisError(f"{folder}: no campaign folder here or in a sub-folder (results.csv, or campaign.json "
                                 "and runs/ of a sweep still running)")
    return found


def runs_table(folder: Path) -> pd.DataFrame:
    """results.csv's columns that the analysis reads, from the finished run folders
    (``runs/<key>/kpis.json`` that parses and says complete); the others are skipped and
    counted in the log. For a campaign whose sweep has not written results.csv yet."""
    rows, skipped = [], 0
    for d in sorted((folder / "runs").iterdir()):
        if d.name.startswith(".") or not d.is_dir():
            continue                                        # a run being written (renamed in when complete)
        parsed = parse_run_key(d.name)
        try:
            doc = json.loads((d / "kpis.json").read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            doc = None
        if parsed is None or not isinstance(doc, dict) or not doc.get("complete") or "kpis" not in doc:
            skipped += 1
            continue
        date, strat, e, pat, weather = parsed
        rows.append({"key": d.name, "date": date, "strategy": strat, "error_pct": e, "pattern": pat,
                     "weather_uncertainty": weather, "shared_from": "", "run_id": doc.get("run_id", ""),
                     **{k: v for k, v in doc["kpis"].items() if isinstance(v, (int, float)) or v is None}})
    if skipped:
        log.warning("%s: %d run folder(s) without a complete kpis.json skipped", folder / "runs", skipped)
    if not rows:
        raise ErrorAnalysisError(f"{folder / 'runs'}: no finished run folder")
    table = pd.DataFrame(rows)
    for col in (ENERGY, DISC):
        table[col] = pd.to_numeric(table[col], errors="coerce")
    return table


def load_folder(folder: Path) -> tuple[pd.DataFrame, dict[str, Any], bool]:
    """(results table, campaign.json, complete): results.csv when the sweep wrote it, else the
    finished run folders (``complete`` False)."""
    from thermalsim.campaign.report import load_campaign_results

    if (folder / "results.csv").is_file():
        try:
            table, manifest = load_campaign_results(folder)
        except ValueError as exc:
            raise ErrorAnalysisError(str(exc)) from None
        return table, manifest, True
    try:
        manifest = json.loads((folder / "campaign.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ErrorAnalysisError(f"{folder / 'campaign.json'}: cannot read ({exc})") from None
    return runs_table(folder), manifest, False


# ---------------------------------------------------------------------------------------------
# which scenario each erroneous run had

def _forecast_strategies(table: pd.DataFrame, manifest: dict[str, Any]) -> list[str]:
    """Strategies whose runs depend on the occupancy prediction (the others are shared runs)."""
    strategies = manifest.get("strategies") or {}
    if strategies:
        return [n for n, s in strategies.items() if s.get("reads_occupancy_forecast") and n in set(table["strategy"])]
    err = table[table["error_pct"] > 0]
    return sorted(s for s, g in err.groupby("strategy") if (g["shared_from"].astype(str) == "").any())


def _plan_hash(keys: Iterable[str]) -> str:
    """campaign.json's plan_hash of a plan's run keys (thermalsim.campaign.plan.Campaign.manifest)."""
    return hashlib.sha256(json.dumps(list(keys)).encode()).hexdigest()[:12]


def _campaign_for(folder: Path, manifest: dict[str, Any], campaign_file: str | None) -> Any:
    """The campaign plan of a folder: ``campaign_file``, else the file campaign.json names, else
    the bundled campaign of that name; refused if its plan is not the folder's (plan_hash)."""
    from thermalsim.campaign.cli import _campaign_path
    from thermalsim.campaign.plan import load_campaign

    tried = [campaign_file] if campaign_file else [manifest.get("source"), manifest.get("name")]
    for cand in tried:
        if not cand:
            continue
        path = _campaign_path(str(cand)) if cand == manifest.get("name") else str(cand)
        if not Path(path).exists():
            continue
        c = load_campaign(path)
        want = manifest.get("plan_hash")
        got = _plan_hash(r.key for r in c.runs)
        if want and got != want:
            if campaign_file:
                raise ErrorAnalysisError(f"{path}: its plan (plan_hash {got}) is not the plan of {folder} "
                                         f"(campaign.json plan_hash {want})")
            log.warning("%s: plan_hash %s differs from %s's %s; not used", path, got, folder, want)
            continue
        return c
    raise ErrorAnalysisError(
        f"{folder}: no run folder keeps its scenario.toml and no campaign file matching campaign.json was found "
        f"(tried {', '.join(str(t) for t in tried if t) or 'nothing: campaign.json names none'}); pass --campaign FILE")


def scenario_texts(folder: Path, table: pd.DataFrame, manifest: dict[str, Any], strategies: Sequence[str],
                   campaign_file: str | None = None) -> dict[tuple[str, float, int], str]:
    """One scenario text per (date, error level, pattern) of the forecast-reading runs.

    The prediction a run gets depends on its seed, rooms, occupancy settings, level and
    pattern, not on the strategy (docs/occupancy.md §7), so one scenario per (date, level,
    pattern) gives every strategy's. A run folder's own ``scenario.toml`` is preferred (it is
    what ran); the rest comes from the campaign plan.
    """
    rows = table[table["strategy"].isin(strategies)].sort_values(["date", "error_pct", "pattern", "strategy"])
    wanted: dict[tuple[str, float, int], str] = {}
    for r in rows.itertuples():
        wanted.setdefault((str(r.date), float(r.error_pct), int(r.pattern)), str(r.key))
    out: dict[tuple[str, float, int], str] = {}
    runs = folder / "runs"
    for k, key in wanted.items():
        p = runs / key / "scenario.toml"
        if p.is_file():
            out[k] = p.read_text(encoding="utf-8")
    missing = [k for k in wanted if k not in out]
    if missing:
        from thermalsim.campaign.plan import RunSpec
        from thermalsim.scenario import scenario_from_text
        c = _campaign_for(folder, manifest, campaign_file)
        run_ids = dict(zip(table["key"].astype(str), table["run_id"].astype(str))) if "run_id" in table else {}
        differ = []
        for date, e, pat in missing:
            key = wanted[(date, e, pat)]
            strat = str(table.loc[table["key"] == key, "strategy"].iloc[0])
            text = c.scenario_text(RunSpec(dt.date.fromisoformat(date), strat, e, pat))
            if key in run_ids and scenario_from_text(text).run_id != run_ids[key]:
                differ.append(key)
            out[(date, e, pat)] = text
        if differ:
            # the run id hashes the whole scenario: a field added to the scenario since the runs
            # changes it although the occupancy draw (seed, rooms, [occupancy]) may be the same
            log.warning("%s: %d of %d rebuilt scenarios have another run id than results.csv (e.g. %s); the "
                        "campaign file or the code changed since the runs - check that [run] seed, the rooms and "
                        "[occupancy] are as they were", folder, len(differ), len(missing), differ[0])
    return out


# ---------------------------------------------------------------------------------------------
# features of the patterns the runs had, and of every candidate the window admits

@dataclass(frozen=True)
class PatternTables:
    """rooms: one row per (date, level, pattern, room) used by the campaign;
    zones: one row per (date, level, pattern) with the zone features of its rooms together;
    candidates: one row per (date, room, level) summarising every candidate of the window."""

    rooms: pd.DataFrame
    zones: pd.DataFrame
    candidates: pd.DataFrame
    draws: pd.DataFrame
    draw_arrays: dict[tuple[str, float], np.ndarray]    # (date, level) -> zone-uncovered room-h of each draw


def _candidate_rows(sp: Any, a_idx: int, levels: Sequence[float], tol: float, date: str, room: str) -> list[dict]:
    from thermalsim.occupancy.injection import candidates

    pool = sp.pool
    actual = pool.bits[a_idx]
    fam_a = source_family(pool.days[a_idx].source)
    rows = []
    for e in levels:
        cand = candidates(pool.distances[a_idx], e, tol, exclude=(a_idx,))
        feats = [pattern_features(actual, pool.bits[i]) for i in cand]
        row: dict[str, Any] = {"date": date, "room": room, "error_pct": float(e), "actual_family": fam_a,
                               "n_candidates": int(cand.size)}
        if feats:
            f = pd.DataFrame(feats)
            same = np.array([source_family(pool.days[i].source) == fam_a for i in cand])
            row["n_same_family"] = int(same.sum())
            row["same_family_pct"] = 100.0 * float(same.mean())
            for col in DRIVERS:
                row[col] = float(f[col].mean())
                # the same feature over the candidates of the actual string's own data set only
                row[f"{col}_same_family"] = float(f.loc[same, col].mean()) if same.any() else float("nan")
        rows.append(row)
    return rows


def zone_draws(pool_bits: np.ndarray, views: np.ndarray, actual_by_room: dict[str, int],
               candidates_by_room: dict[str, np.ndarray], zones: dict[str, tuple[str, ...]], n_draws: int,
               rng: np.random.Generator) -> np.ndarray:
    """Occupied room-hours with no room of the zone predicted occupied [room-h], for
    ``n_draws`` joint draws of one prediction per room, each uniformly from the room's own
    candidates (what the injector does: the rooms' picks are independent, docs/occupancy.md §6).

    ``views``: every pool string in the controller's 10-min view (features.controller_view),
    ``(n, 2880)`` bool. Returns ``(n_draws,)`` float.
    """
    out = np.zeros(n_draws)
    for rooms in zones.values():
        a = np.array([pool_bits[actual_by_room[r]] for r in rooms], dtype=bool)          # (R, L)
        picks = np.stack([rng.choice(candidates_by_room[r], size=n_draws) for r in rooms], axis=1)  # (n, R)
        any_p = views[picks].any(axis=1)                                                   # (n, L)
        out += (a[None, :, :] & ~any_p[:, None, :]).sum(axis=(1, 2)) * (TICK_S / 3600.0)
    return out


def _zone_draw_rows(sp: Any, views: np.ndarray, asg: Any, zones: dict[str, tuple[str, ...]], levels: Sequence[float],
                    sc: Any, date: str, n_draws: int) -> list[dict[str, Any]]:
    """Per level, the zone-uncovered room-hours of ``n_draws`` joint draws from every room's
    window (all candidates, and the candidates of the actual string's own data set only)."""
    from thermalsim.occupancy.injection import candidates, selection_rng

    pool = sp.pool
    actual_by_room = {p.room: p.actual_index for p in asg.picks if p.day == 0}
    fam = [source_family(d.source) for d in pool.days]
    rows = []
    for e in levels:
        for mode in ("all", "same data set"):
            cand = {}
            for room, a_idx in actual_by_room.items():
                c = candidates(pool.distances[a_idx], e, sc.occupancy_tolerance_pct, exclude=(a_idx,))
                if mode != "all":
                    c = c[[fam[i] == fam[a_idx] for i in c]] if c.size else c
                cand[room] = c
            row: dict[str, Any] = {"date": date, "error_pct": float(e), "candidates": mode,
                                   "n_draws": n_draws, "min_candidates": min(int(c.size) for c in cand.values())}
            if row["min_candidates"] > 0:
                # a generator of its own per (seed, date's day 0, level): reproducible, not the injector's stream
                rng = selection_rng(sc.seed, 0, f"zone-draws/{mode}", float(e))
                d = zone_draws(pool.bits, views, actual_by_room, cand, zones, n_draws, rng)
                row["_draws"] = d
                row.update({"zone_uncovered_room_h_mean": float(d.mean()),
                            "zone_uncovered_room_h_p90": float(np.percentile(d, 90))})
            rows.append(row)
    return rows


def controller_views(pool_bits: np.ndarray) -> np.ndarray:
    """Every pool string in the controller's 10-min view (features.controller_view), bool."""
    f = forecast_10min(pool_bits)
    return np.repeat(f, pool_bits.shape[1] // f.shape[1], axis=1).astype(bool)


def pattern_tables(texts: dict[tuple[str, float, int], str], *, progress: bool = False,
                   n_draws: int = 2000) -> PatternTables:
    """Features of every (date, level, pattern, room) prediction, of every candidate, and of
    ``n_draws`` joint draws per (date, level) (:func:`zone_draws`)."""
    from tqdm import tqdm

    from thermalsim.occupancy.setup import PoolMemo, scenario_assignment, scenario_pool
    from thermalsim.scenario import scenario_from_text

    memo = PoolMemo()
    rows: list[dict[str, Any]] = []
    cand_rows: list[dict[str, Any]] = []
    seen_actuals: set[tuple[str, str]] = set()
    levels_by_date: dict[str, list[float]] = {}
    for (date, e, _), _t in texts.items():
        if e > 0 and e not in levels_by_date.setdefault(date, []):
            levels_by_date[date].append(e)
    zone_rows: list[dict[str, Any]] = []
    draw_rows: list[dict[str, Any]] = []
    drawn: set[str] = set()
    views: dict[int, np.ndarray] = {}
    for (date, e, pat), text in tqdm(sorted(texts.items()), desc="patterns", unit="run", disable=not progress):
        sc = scenario_from_text(text)
        sp = scenario_pool(sc, memo=memo)
        asg = scenario_assignment(sc, sp)
        zones = {z.id: tuple(z.room_ids) for z in sc.building.zones}
        per_day = []
        for day in range(sc.warmup_days, sc.warmup_days + sc.days):
            sl = slice(day * SAMPLES_PER_DAY, (day + 1) * SAMPLES_PER_DAY)
            per_day.append(zone_features({r: v[sl] for r, v in asg.actual.items()},
                                         {r: v[sl] for r, v in asg.predicted.items()}, zones))
        zone_rows.append({"date": date, "error_pct": e, "pattern": pat,
                          "zone_uncovered_room_h": float(sum(d["zone_uncovered_room_h"] for d in per_day)),
                          "zone_uncovered_pct": float(np.mean([d["zone_uncovered_pct"] for d in per_day])),
                          "zone_arrival_delay_h": float(np.nanmean([d["zone_arrival_delay_h"] for d in per_day]))})
        for pick in asg.picks:
            if pick.day >= sc.warmup_days + sc.days or pick.day < sc.warmup_days:
                continue                                     # warm-up and look-ahead days are not evaluated
            sl = slice(pick.day * SAMPLES_PER_DAY, (pick.day + 1) * SAMPLES_PER_DAY)
            f = pattern_features(asg.actual[pick.room][sl], asg.predicted[pick.room][sl])
            fam_a = source_family(pick.actual_source)
            fam_p = source_family(pick.predicted_source)
            rows.append({"date": date, "error_pct": e, "pattern": pat, "room": pick.room,
                         "actual": f"{pick.actual_space} {pick.actual_date}", "actual_family": fam_a,
                         "predicted_index": pick.predicted_index, "predicted_family": fam_p,
                         "predicted_generated": pick.predicted_source.startswith("generated:"),
                         "same_family": fam_a == fam_p, **f})
            if (date, pick.room) not in seen_actuals:
                seen_actuals.add((date, pick.room))
                cand_rows += _candidate_rows(sp, pick.actual_index, levels_by_date.get(date, []),
                                             sc.occupancy_tolerance_pct, date, pick.room)
        if date not in drawn and sc.days == 1 and sc.warmup_days == 0:
            drawn.add(date)
            if id(sp) not in views:
                views = {id(sp): controller_views(sp.pool.bits)}       # one pool per campaign: keep the last
            draw_rows += _zone_draw_rows(sp, views[id(sp)], asg, zones, levels_by_date.get(date, []), sc, date, n_draws)
    arrays = {(r["date"], r["error_pct"]): r.pop("_draws") for r in draw_rows
              if r["candidates"] == "all" and "_draws" in r}
    for r in draw_rows:
        r.pop("_draws", None)
    return PatternTables(pd.DataFrame(rows), pd.DataFrame(zone_rows), pd.DataFrame(cand_rows),
                         pd.DataFrame(draw_rows), arrays)


# ---------------------------------------------------------------------------------------------
# runs: discomfort increase and robustness beside their patterns

def run_tables(table: pd.DataFrame, rooms_feat: pd.DataFrame, zones_feat: pd.DataFrame, strategies: Sequence[str], *,
               energy_tol_kwh: float = ENERGY_TOL_KWH, discomfort_tol_pp: float = DISC_TOL_PP
               ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(runs, room_runs): per erroneous run of a forecast-reading strategy its energy and
    discomfort increase over the day's 0 % run [kWh, pp], robust (Eq. 14) or why not, and the
    run's pattern features (rooms weighted by their actual occupied hours; arrival delay also
    as the maximum over rooms); per (run, room) the room's discomfort increase [pp] beside
    the room's features; the run's zone features (:data:`ZONE_DRIVERS`) beside it."""
    rooms = sorted(rooms_feat["room"].unique()) if not rooms_feat.empty else []
    runs, room_runs = [], []
    zfeat = zones_feat.set_index(["date", "error_pct", "pattern"]) if not zones_feat.empty else None
    feat = rooms_feat.set_index(["date", "error_pct", "pattern", "room"]).sort_index()
    for (date, strat), g in table[table["strategy"].isin(strategies)].groupby(["date", "strategy"], sort=True):
        ref = g[g["error_pct"] == 0]
        if ref.empty:
            continue
        ref0 = ref.iloc[0]
        err = g[g["error_pct"] > 0]
        ok = within_limits(err[ENERGY].to_numpy(float), err[DISC].to_numpy(float), float(ref0[ENERGY]),
                           float(ref0[DISC]), energy_tol_kwh, discomfort_tol_pp)
        for r, robust in zip(err.itertuples(index=False), ok):
            rd = r._asdict()
            d_e = float(rd[ENERGY]) - float(ref0[ENERGY])
            d_d = float(rd[DISC]) - float(ref0[DISC])
            row: dict[str, Any] = {"date": date, "strategy": strat, "error_pct": float(rd["error_pct"]),
                                   "pattern": int(rd["pattern"]), "d_energy_kwh": d_e, "d_disc_pp": d_d,
                                   "robust": bool(robust), "fail_energy": abs(d_e) > energy_tol_kwh,
                                   "fail_comfort": not (abs(d_d) <= discomfort_tol_pp)}
            key = (date, float(rd["error_pct"]), int(rd["pattern"]))
            if zfeat is not None and key in zfeat.index:
                row.update({c: float(zfeat.loc[key, c]) for c in ZONE_DRIVERS})
            try:
                f = feat.loc[key]
            except KeyError:
                f = None
            if f is not None and len(f):
                w = f["actual_occupied_h"].to_numpy(float)
                for col in DRIVERS:
                    v = f[col].to_numpy(float)
                    m = np.isfinite(v)
                    row[col] = float(np.average(v[m], weights=w[m])) if m.any() and w[m].sum() > 0 else float("nan")
                row["arrival_delay_max_h"] = float(f["arrival_delay_h"].max())
                row["cross_family_rooms"] = int((~f["same_family"].astype(bool)).sum())
                for room in rooms:
                    col = f"disc_pct_{room}"
                    if col in rd and room in f.index:
                        fr = f.loc[room]
                        room_runs.append({"date": date, "strategy": strat, "error_pct": key[1], "pattern": key[2],
                                          "room": room, "d_disc_pp": float(rd[col]) - float(ref0[col]),
                                          "occupied_h": float(fr["actual_occupied_h"]),
                                          "actual_family": fr["actual_family"],
                                          "predicted_family": fr["predicted_family"],
                                          **{c: float(fr[c]) for c in DRIVERS}})
            runs.append(row)
    return pd.DataFrame(runs), pd.DataFrame(room_runs)


def _corr(x: pd.Series, y: pd.Series) -> float:
    m = np.isfinite(x.to_numpy(float)) & np.isfinite(y.to_numpy(float))
    if m.sum() < 3 or np.std(x[m]) == 0 or np.std(y[m]) == 0:
        return float("nan")
    return float(np.corrcoef(x[m], y[m])[0, 1])


def level_summary(runs: pd.DataFrame, room_runs: pd.DataFrame) -> pd.DataFrame:
    """Per (strategy, level): robust %, failures, mean increases, mean pattern features, the
    correlation of each feature with the discomfort increase (room level: each room's own
    increase against its own prediction), and the share of rooms predicted from another data set."""
    out = []
    for (strat, e), g in runs.groupby(["strategy", "error_pct"], sort=True):
        rr = room_runs[(room_runs["strategy"] == strat) & (room_runs["error_pct"] == e)] if not room_runs.empty \
            else room_runs
        row: dict[str, Any] = {"strategy": strat, "error_pct": e, "n_runs": len(g),
                               "robust_pct": 100.0 * float(g["robust"].mean()),
                               "n_fail_comfort": int(g["fail_comfort"].sum()),
                               "n_fail_energy": int(g["fail_energy"].sum()),
                               "d_disc_mean_pp": float(g["d_disc_pp"].mean()),
                               "d_energy_mean_kwh": float(g["d_energy_kwh"].mean())}
        for col in DRIVERS + ZONE_DRIVERS + ("arrival_delay_max_h",):
            if col in g:
                row[f"{col}_mean"] = float(g[col].mean())
        if "cross_family_rooms" in g and not rr.empty:
            row["cross_family_room_pct"] = 100.0 * float((rr["actual_family"] != rr["predicted_family"]).mean())
        for col in DRIVERS:
            if not rr.empty:
                row[f"r_room_{col}"] = _corr(rr[col], rr["d_disc_pp"])
        for col in ZONE_DRIVERS + ("arrival_delay_h", "under_pct"):
            if col in g:
                row[f"r_run_{col}"] = _corr(g[col], g["d_disc_pp"])
                if not g["robust"].all():
                    row[f"{col}_failing_mean"] = float(g.loc[~g["robust"], col].mean())
                if g["robust"].any():
                    row[f"{col}_robust_mean"] = float(g.loc[g["robust"], col].mean())
        out.append(row)
    return pd.DataFrame(out)


def family_summary(room_runs: pd.DataFrame) -> pd.DataFrame:
    """Per (strategy, level, actual data set, predicted data set): rooms, mean discomfort
    increase [pp], mean arrival delay [h] and under-prediction [%]."""
    if room_runs.empty:
        return room_runs
    g = room_runs.groupby(["strategy", "error_pct", "actual_family", "predicted_family"], sort=True)
    return g.agg(n_rooms=("d_disc_pp", "size"), d_disc_mean_pp=("d_disc_pp", "mean"),
                 arrival_delay_mean_h=("arrival_delay_h", "mean"), under_mean_pct=("under_pct", "mean"),
                 first_hour_under_mean_min=("first_hour_under_min", "mean")).reset_index()


def draw_summary(draws: pd.DataFrame, zones_used: pd.DataFrame) -> pd.DataFrame:
    """Per level and candidate set: mean over dates of the mean zone-uncovered room-hours of
    the many joint draws, beside the mean over the campaign's own patterns [room-h]."""
    if draws.empty:
        return draws
    ok = draws.dropna(subset=["zone_uncovered_room_h_mean"])
    out = ok.groupby(["error_pct", "candidates"]).agg(
        n_dates=("date", "nunique"), n_draws=("n_draws", "first"),
        zone_uncovered_room_h_mean=("zone_uncovered_room_h_mean", "mean"),
        zone_uncovered_room_h_p90=("zone_uncovered_room_h_p90", "mean")).reset_index()
    missing = draws[draws["zone_uncovered_room_h_mean"].isna()].groupby(["error_pct", "candidates"]).size()
    out["n_dates_without_candidates"] = [int(missing.get((e, m), 0)) for e, m in zip(out["error_pct"],
                                                                                     out["candidates"])]
    if not zones_used.empty:
        used = zones_used.groupby("error_pct")["zone_uncovered_room_h"].mean()
        out["campaign_patterns_mean"] = [float(used.get(e, float("nan"))) for e in out["error_pct"]]
    return out


def logistic_fit(x: np.ndarray, y: np.ndarray, iterations: int = 50) -> tuple[float, float]:
    """(b0, b1) of P(y = 1) = 1 / (1 + exp(-(b0 + b1 x))) by Newton's method (maximum likelihood);
    a fixed number of iterations, a small ridge keeps a separable sample finite."""
    X = np.column_stack([np.ones_like(x, dtype=float), np.asarray(x, dtype=float)])
    y = np.asarray(y, dtype=float)
    b = np.zeros(2)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(X @ b)))
        grad = X.T @ (y - p) - 1e-6 * b
        hess = X.T @ (X * (p * (1 - p))[:, None]) + 1e-6 * np.eye(2)
        b = b + np.linalg.solve(hess, grad)
    return float(b[0]), float(b[1])


def predicted_robustness(runs: pd.DataFrame, arrays: dict[tuple[str, float], np.ndarray],
                         feature: str = "zone_uncovered_room_h") -> pd.DataFrame:
    """Per strategy and level: robust % predicted from ``feature`` alone. A logistic model of
    "run not robust" on the feature is fitted over ALL the strategy's erroneous runs (no level
    term), then applied (i) to the campaign's own runs and (ii) to the many joint draws per date
    (:func:`zone_draws`), i.e. to the error model's distribution rather than to 15 patterns.
    If the feature is the mechanism, (ii) follows the measured robust % across levels."""
    out = []
    for strat, g in runs.groupby("strategy", sort=True):
        ok = np.isfinite(g[feature].to_numpy(float))
        if ok.sum() < 3 or g["robust"].all() or not g["robust"].any():
            continue
        b0, b1 = logistic_fit(g.loc[ok, feature].to_numpy(float), (~g.loc[ok, "robust"]).to_numpy(float))
        p_ok = lambda x: 100.0 * float(np.mean(1.0 - 1.0 / (1.0 + np.exp(-(b0 + b1 * np.asarray(x))))))  # noqa: E731
        for e, ge in g.groupby("error_pct"):
            dates = sorted(set(ge["date"]))
            draws = [p_ok(arrays[(d, float(e))]) for d in dates if (d, float(e)) in arrays]
            out.append({"strategy": strat, "error_pct": float(e), "robust_pct": 100.0 * float(ge["robust"].mean()),
                        "predicted_campaign_pct": p_ok(ge[feature].to_numpy(float)),
                        "predicted_draws_pct": float(np.mean(draws)) if draws else float("nan"),
                        "n_dates_drawn": len(draws), "b0": b0, "b1_per_room_h": b1})
    return pd.DataFrame(out)


def candidate_summary(cands: pd.DataFrame) -> pd.DataFrame:
    """Per level: the mean over the campaign's (date, room) actual strings of the mean feature
    over every candidate of the window - the expected features of one injector draw."""
    if cands.empty:
        return cands
    cols = [c for c in DRIVERS + ("same_family_pct",) + tuple(f"{d}_same_family" for d in DRIVERS) if c in cands]
    agg = {"n_day_rooms": ("room", "size"), "n_candidates_median": ("n_candidates", "median")}
    agg.update({f"{c}_mean": (c, "mean") for c in cols})
    return cands.groupby("error_pct").agg(**agg).reset_index()


# ---------------------------------------------------------------------------------------------
# is a difference between two levels more than the sampling of days and patterns?

def level_difference(runs: pd.DataFrame, strategy: str, level_a: float, level_b: float, *, n_boot: int = 2000,
                     seed: int = 2018) -> dict[str, Any]:
    """Robust % at ``level_b`` minus at ``level_a`` for one strategy [percentage points], with
    95 % percentile intervals from (i) resampling days (paired: a day's two levels move
    together) and (ii) resampling days and then, within each drawn day and level, its patterns
    (the patterns of two levels are different draws, so they are resampled independently);
    and the days on which b is above / below / equal to a."""
    g = runs[(runs["strategy"] == strategy) & runs["error_pct"].isin([level_a, level_b])]
    dates = sorted(set(g.loc[g["error_pct"] == level_a, "date"]) & set(g.loc[g["error_pct"] == level_b, "date"]))
    if not dates:
        return {"strategy": strategy, "level_a": level_a, "level_b": level_b, "n_days": 0}
    per = {(d, e): gg["robust"].to_numpy(bool) for (d, e), gg in g.groupby(["date", "error_pct"])}
    ra = np.array([per[(d, level_a)].mean() for d in dates]) * 100.0
    rb = np.array([per[(d, level_b)].mean() for d in dates]) * 100.0
    diff = rb - ra
    rng = np.random.default_rng(seed)
    n = len(dates)
    idx = rng.integers(0, n, size=(n_boot, n))
    days_draws = diff[idx].mean(axis=1)
    both = np.empty(n_boot)
    for b in range(n_boot):
        tot = 0.0
        for i in idx[b]:
            xa, xb = per[(dates[i], level_a)], per[(dates[i], level_b)]
            tot += _resampled_mean(rng, xb) - _resampled_mean(rng, xa)
        both[b] = 100.0 * tot / n
    lo_d, hi_d = np.percentile(days_draws, [2.5, 97.5])
    lo_b, hi_b = np.percentile(both, [2.5, 97.5])
    return {"strategy": strategy, "level_a": level_a, "level_b": level_b, "n_days": n,
            "robust_a_pct": float(ra.mean()), "robust_b_pct": float(rb.mean()), "diff_pp": float(diff.mean()),
            "ci_days_low": float(lo_d), "ci_days_high": float(hi_d), "ci_days_patterns_low": float(lo_b),
            "ci_days_patterns_high": float(hi_b), "p_days_patterns_le0": float(np.mean(both <= 0)),
            "days_b_above": int((diff > 0).sum()), "days_b_below": int((diff < 0).sum()),
            "days_equal": int((diff == 0).sum())}


def _resampled_mean(rng: np.random.Generator, x: np.ndarray) -> float:
    """Mean of a resample with replacement of ``x`` (a day's robust flags at one level)."""
    return float(x[rng.integers(0, x.size, size=x.size)].mean()) if x.size else float("nan")


# ---------------------------------------------------------------------------------------------
# the command

@dataclass(frozen=True)
class ErrorAnalysis:
    name: str
    complete: bool                 # False: from the finished run folders of a sweep still running
    rooms: pd.DataFrame
    zones: pd.DataFrame
    candidates: pd.DataFrame
    runs: pd.DataFrame
    room_runs: pd.DataFrame
    levels: pd.DataFrame
    candidate_levels: pd.DataFrame
    draws: pd.DataFrame
    draw_levels: pd.DataFrame
    predicted: pd.DataFrame
    families: pd.DataFrame
    differences: pd.DataFrame


def analyse_folder(folder: Path, *, campaign_file: str | None = None, n_boot: int = 2000, n_draws: int = 2000,
                   progress: bool = False) -> ErrorAnalysis:
    """Every table of the analysis for one campaign folder (see the module docstring)."""
    table, manifest, complete = load_folder(folder)
    if "weather_uncertainty" in table and (table["weather_uncertainty"].astype(str) != "none").any():
        log.warning("%s: runs with weather-forecast uncertainty left out (each is compared with the 0 %% run "
                    "without it)", folder)
        table = table[table["weather_uncertainty"].astype(str) == "none"]
    strategies = _forecast_strategies(table, manifest)
    if not strategies:
        raise ErrorAnalysisError(f"{folder / 'results.csv'}: no strategy reads the occupancy forecast; "
                                 "nothing depends on the error level")
    if not (table["error_pct"] > 0).any():
        raise ErrorAnalysisError(f"{folder / 'results.csv'}: no erroneous run (every error_pct is 0)")
    texts = scenario_texts(folder, table, manifest, strategies, campaign_file)
    pt = pattern_tables(texts, progress=progress, n_draws=n_draws)
    runs, room_runs = run_tables(table, pt.rooms, pt.zones, strategies)
    levels = level_summary(runs, room_runs)
    diffs = []
    errs = sorted(e for e in runs["error_pct"].unique())
    for strat in strategies:
        for a, b in zip(errs, errs[1:]):
            diffs.append(level_difference(runs, strat, a, b, n_boot=n_boot))
    name = str(manifest.get("season") or folder.name)
    if not complete:
        log.warning("%s: no results.csv (sweep not finished): %d finished runs analysed", folder, len(table))
    return ErrorAnalysis(name, complete, pt.rooms, pt.zones, pt.candidates, runs, room_runs, levels, candidate_summary(pt.candidates),
                         pt.draws, draw_summary(pt.draws, pt.zones), predicted_robustness(runs, pt.draw_arrays),
                         family_summary(room_runs), pd.DataFrame(diffs))


def _fmt(v: Any, nd: int = 2) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(float(v)) else f"{float(v):.{nd}f}"
    return str(v)


def markdown_table(frame: pd.DataFrame, columns: Sequence[tuple[str, str]], nd: int = 2) -> str:
    """A Markdown table of ``frame``'s ``(column, header)`` pairs; absent columns left out."""
    cols = [(c, h) for c, h in columns if c in frame]
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in frame.to_dict("records"):            # per-column types kept (iterrows would make ints floats)
        lines.append("| " + " | ".join(f"{r[c]:g}" if c in ("error_pct", "level_a", "level_b") else _fmt(r[c], nd)
                                       for c, _ in cols) + " |")
    return "\n".join(lines)


LEVEL_COLUMNS: tuple[tuple[str, str], ...] = (
    ("strategy", "strategy"), ("error_pct", "error %"), ("n_runs", "runs"), ("robust_pct", "robust %"),
    ("n_fail_comfort", "fail comfort"), ("d_disc_mean_pp", "mean ΔD [pp]"),
    ("zone_uncovered_room_h_mean", "zone uncovered [room-h]"),
    ("zone_uncovered_room_h_failing_mean", "… failing runs"), ("zone_uncovered_room_h_robust_mean", "… robust runs"),
    ("r_run_zone_uncovered_room_h", "r(ΔD, zone uncovered)"), ("zone_arrival_delay_h_mean", "zone arrival delay [h]"),
    ("arrival_delay_h_mean", "room arrival delay [h]"), ("r_run_arrival_delay_h", "r(ΔD, room delay)"),
    ("under_pct_mean", "under [% occ]"), ("r_run_under_pct", "r(ΔD, under)"), ("over_pct_mean", "over [% empty]"),
    ("cross_family_room_pct", "other data set [% rooms]"))
CANDIDATE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("error_pct", "error %"), ("n_day_rooms", "(day, room)s"), ("n_candidates_median", "candidates (median)"),
    ("arrival_delay_h_mean", "arrival delay [h]"), ("first_hour_under_min_mean", "1st-hour under [min]"),
    ("under_pct_mean", "under [% occ]"), ("over_pct_mean", "over [% empty]"),
    ("departure_early_h_mean", "early departure [h]"), ("same_family_pct_mean", "same data set [%]"),
    ("arrival_delay_h_same_family_mean", "same data set only: arrival delay [h]"),
    ("under_pct_same_family_mean", "under [% occ]"), ("over_pct_same_family_mean", "over [% empty]"))
DRAW_COLUMNS: tuple[tuple[str, str], ...] = (
    ("error_pct", "error %"), ("candidates", "candidates"), ("n_dates", "dates"), ("n_draws", "draws per date"),
    ("zone_uncovered_room_h_mean", "zone uncovered, mean [room-h]"), ("zone_uncovered_room_h_p90", "90th pct"),
    ("campaign_patterns_mean", "campaign's 15 patterns [room-h]"),
    ("n_dates_without_candidates", "dates without candidates"))
PREDICTED_COLUMNS: tuple[tuple[str, str], ...] = (
    ("strategy", "strategy"), ("error_pct", "error %"), ("robust_pct", "robust % (campaign)"),
    ("predicted_campaign_pct", "predicted, campaign's patterns"), ("predicted_draws_pct", "predicted, many draws"),
    ("n_dates_drawn", "dates"))
DIFF_COLUMNS: tuple[tuple[str, str], ...] = (
    ("strategy", "strategy"), ("level_a", "a %"), ("level_b", "b %"), ("robust_a_pct", "robust a"),
    ("robust_b_pct", "robust b"), ("diff_pp", "b − a [pp]"), ("ci_days_low", "95 % CI days: low"),
    ("ci_days_high", "high"), ("ci_days_patterns_low", "95 % CI days+patterns: low"),
    ("ci_days_patterns_high", "high"), ("days_b_above", "days b > a"), ("days_b_below", "days b < a"))
FAMILY_COLUMNS: tuple[tuple[str, str], ...] = (
    ("strategy", "strategy"), ("error_pct", "error %"), ("actual_family", "actual from"),
    ("predicted_family", "predicted from"), ("n_rooms", "rooms"), ("d_disc_mean_pp", "mean ΔD room [pp]"),
    ("arrival_delay_mean_h", "arrival delay [h]"), ("under_mean_pct", "under [% occ]"))


def analysis_markdown(res: ErrorAnalysis) -> str:
    """The short Markdown page of one campaign's analysis."""
    units = "\n".join(f"- `{k}`: {v}" for k, v in {**FEATURE_UNITS, **ZONE_FEATURE_UNITS}.items())
    partial = "" if res.complete else (" (PARTIAL: no results.csv yet; the finished run folders only)")
    return "\n\n".join([
        f"# Error levels: {res.name}{partial}",
        "Per strategy and error level: robustness (Eq. 14: ±20 kWh and ±5 pp of the day's perfect prediction), "
        "the mean discomfort increase ΔD over the 0 % run, the mean features of the runs' patterns (room features "
        "weighted by the rooms' occupied hours), the correlation r over the level's runs of each run's ΔD with the "
        "feature, and the share of rooms whose prediction was drawn from (or generated like) another data set than "
        "their actual day. 'Zone uncovered': occupied room-time during which no room of the zone is predicted "
        "occupied (a zone's rooms share one supply).",
        markdown_table(res.levels, LEVEL_COLUMNS),
        "## Every candidate the window admits (what one draw of the injector gives on average)",
        markdown_table(res.candidate_levels, CANDIDATE_COLUMNS),
        "## Many joint draws per level: occupied room-hours with no room of the zone predicted occupied",
        "Each draw picks one candidate per room uniformly from its window, as the injector does; 'same data set': "
        "only candidates of the actual string's own data set (closer to the paper's pool of one population).",
        markdown_table(res.draw_levels, DRAW_COLUMNS),
        "## Robustness predicted from the zone-uncovered time alone",
        "A logistic model of 'not robust' on the run's zone-uncovered room-hours, fitted over all levels together "
        "(no level term), applied to the campaign's runs and to the many joint draws per date above.",
        markdown_table(res.predicted, PREDICTED_COLUMNS, nd=1),
        "## Robustness between neighbouring levels (bootstrap, 95 %)",
        markdown_table(res.differences, DIFF_COLUMNS, nd=1),
        "## Discomfort increase by data set of the actual and of the predicted string",
        markdown_table(res.families, FAMILY_COLUMNS),
        "## Features\n" + units,
    ]) + "\n"


def write_analysis(res: ErrorAnalysis, out_dir: Path) -> dict[str, Path]:
    """CSV tables and the Markdown page, prefixed with the campaign's season (or name)."""
    out = ensure_dir(out_dir)
    written: dict[str, Path] = {}
    for name, frame in (("patterns", res.rooms), ("zones", res.zones), ("candidates", res.candidates), ("runs", res.runs),
                        ("room_runs", res.room_runs), ("levels", res.levels),
                        ("candidate_levels", res.candidate_levels), ("draws", res.draws),
                        ("draw_levels", res.draw_levels), ("predicted_robustness", res.predicted),
                        ("families", res.families),
                        ("level_differences", res.differences)):
        p = out / f"{res.name}_error_{name}.csv"
        with atomic_path(p) as tmp:
            frame.to_csv(tmp, index=False)
        written[name] = p
    md = out / f"{res.name}_error_levels.md"
    write_text(md, analysis_markdown(res))
    written["markdown"] = md
    return written
