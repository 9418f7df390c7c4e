"""Re-simulate chosen erroneous campaign runs with one kind of prediction error removed.

A causal check of what ``thermalsim analyse-errors`` finds by correlation
(docs/results/error-levels.md): for a run of a campaign folder (its scenario rebuilt as the
analysis does), the occupancy service is given the run's own predicted strings edited on the
simulated day, room by room, and the run is simulated in-process like a campaign run
(thermalsim.campaign.runner.execute_run: real services, real HiGHS, streaming KPIs):

* ``as-run``    - unchanged (must reproduce results.csv: the determinism check);
* ``no-under``  - predicted |= actual: every occupied sample predicted occupied (only the
  over-prediction is left);
* ``arrival``   - the samples from the actual arrival up to the predicted arrival copied from
  the actual day (the late arrival removed, nothing else);
* ``departure`` - the samples from the predicted departure to the actual departure copied from
  the actual day (the early departure removed, nothing else);
* ``no-over``   - predicted &= actual: every empty sample predicted empty (only the
  under-prediction is left);
* ``zone-cover`` - where a room is occupied while no room of its zone is predicted occupied
  (the MPC's 10-min view), that room is predicted occupied; every other error is kept;
* ``zone-only`` - every under-predicted sample predicted occupied EXCEPT those the zone leaves
  uncovered (the converse: only the zone-uncovered under-prediction is left).

The edit is the intervention: it replaces ``thermalsim.occupancy.setup.scenario_assignment``
for the duration of one run (the occupancy service calls it when its core is built), so every
other part of the run is the campaign's. Usage::

    nice -n 10 python tools/error_level_intervention.py docs/results/paper/winter \\
        --runs 2016-01-21_mpc-ns_e15_p8 ... --variants as-run no-under arrival departure --out out.csv

``--pick N`` instead takes, per error level given with ``--levels``, the N failing runs of
``--strategy`` with the largest discomfort increase (from ``<season>_error_runs.csv`` of the
analysis, ``--analysis DIR``).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as dt
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pandas as pd

from thermalsim.occupancy.strings import SAMPLES_PER_DAY

Edit = Callable[[np.ndarray, np.ndarray], np.ndarray]
ZoneEdit = Callable[[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, tuple[str, ...]]],
                    dict[str, np.ndarray]]


def _span(bits: np.ndarray) -> tuple[int, int] | None:
    nz = np.flatnonzero(bits)
    return (int(nz[0]), int(nz[-1]) + 1) if nz.size else None


def _arrival(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = p.copy()
    sa, sp = _span(a), _span(p)
    if sa is not None:
        stop = sp[0] if sp is not None else SAMPLES_PER_DAY
        if stop > sa[0]:
            out[sa[0]:stop] = a[sa[0]:stop]
    return out


def _departure(a: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = p.copy()
    sa, sp = _span(a), _span(p)
    if sa is not None:
        start = sp[1] if sp is not None else 0
        if sa[1] > start:
            out[start:sa[1]] = a[start:sa[1]]
    return out


def _uncovered(actual: dict[str, np.ndarray], predicted: dict[str, np.ndarray],
               zones: dict[str, tuple[str, ...]]) -> dict[str, np.ndarray]:
    """Per room, its occupied samples during which no room of its zone is predicted occupied."""
    from thermalsim.occupancy.features import controller_view

    out = {}
    for rooms in zones.values():
        any_p = np.array([controller_view(predicted[r]) for r in rooms], dtype=bool).any(axis=0)
        for r in rooms:
            out[r] = actual[r].astype(bool) & ~any_p
    return out


def _zone_cover(actual, predicted, zones):  # type: ignore[no-untyped-def]
    unc = _uncovered(actual, predicted, zones)
    return {r: (predicted[r] | unc[r]).astype(np.uint8) for r in predicted}


def _zone_only(actual, predicted, zones):  # type: ignore[no-untyped-def]
    unc = _uncovered(actual, predicted, zones)
    return {r: (predicted[r] | (actual[r].astype(bool) & ~unc[r])).astype(np.uint8) for r in predicted}


ZONE_EDITS: dict[str, ZoneEdit] = {"zone-cover": _zone_cover, "zone-only": _zone_only}

EDITS: dict[str, Edit | None] = {
    "as-run": None,
    "no-under": lambda a, p: (p | a).astype(np.uint8),
    "arrival": _arrival,
    "departure": _departure,
    "no-over": lambda a, p: (p & a).astype(np.uint8),
}


@contextlib.contextmanager
def edited_predictions(variant: str, day: int = 0) -> Iterator[None]:
    """Within the block, every scenario assignment has its predictions of ``day`` edited."""
    import thermalsim.occupancy.setup as setup

    if EDITS.get(variant) is None and variant not in ZONE_EDITS:
        yield
        return
    original = setup.scenario_assignment

    def patched(sc, sp):  # type: ignore[no-untyped-def]
        asg = original(sc, sp)
        sl = slice(day * SAMPLES_PER_DAY, (day + 1) * SAMPLES_PER_DAY)
        act = {r: np.asarray(a[sl]) for r, a in asg.actual.items()}
        pred = {r: np.asarray(p[sl]) for r, p in asg.predicted.items()}
        if variant in ZONE_EDITS:
            zones = {z.id: tuple(z.room_ids) for z in sc.building.zones}
            new = ZONE_EDITS[variant](act, pred, zones)
        else:
            edit = EDITS[variant]
            assert edit is not None
            new = {r: edit(act[r], pred[r]) for r in pred}
        predicted = {}
        for room, p in asg.predicted.items():
            q = np.array(p, copy=True)
            q[sl] = new[room]
            q.setflags(write=False)
            predicted[room] = q
        return dataclasses.replace(asg, predicted=predicted)

    setup.scenario_assignment = patched
    try:
        yield
    finally:
        setup.scenario_assignment = original


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="campaign folder (results.csv, campaign.json)")
    ap.add_argument("--runs", nargs="*", default=[], help="run keys, e.g. 2016-01-21_mpc-ns_e15_p8")
    ap.add_argument("--pick", type=int, default=0, help="failing runs per level with the largest discomfort increase")
    ap.add_argument("--levels", nargs="*", type=float, default=[15.0, 20.0])
    ap.add_argument("--strategy", default="mpc-ns")
    ap.add_argument("--analysis", help="folder of `thermalsim analyse-errors` output (for --pick)")
    ap.add_argument("--variants", nargs="+", default=["as-run", "no-under", "arrival", "departure"],
                    choices=list(EDITS) + list(ZONE_EDITS))
    ap.add_argument("--campaign", help="campaign TOML (as for analyse-errors)")
    ap.add_argument("--out", required=True, help="CSV of the results (written after every run)")
    args = ap.parse_args(argv)

    from thermalsim.campaign.errors import scenario_texts
    from thermalsim.campaign.report import load_campaign_results
    from thermalsim.campaign.runner import execute_run

    folder = Path(args.folder)
    table, manifest = load_campaign_results(folder)
    keys = list(args.runs)
    if args.pick:
        runs = pd.read_csv(Path(args.analysis) / f"{manifest['season']}_error_runs.csv")
        for e in args.levels:
            g = runs[(runs["strategy"] == args.strategy) & (runs["error_pct"] == e) & ~runs["robust"]]
            for r in g.sort_values("d_disc_pp", ascending=False).head(args.pick).itertuples():
                keys.append(f"{r.date}_{args.strategy}_e{r.error_pct:g}_p{r.pattern}")
    by_key = table.set_index("key")
    rows = []
    for key in keys:
        row = by_key.loc[key]
        date, strat = str(row["date"]), str(row["strategy"])
        texts = scenario_texts(folder, table[table["key"].isin([key, f"{date}_{strat}_e0_p0"])], manifest,
                               [strat], args.campaign)
        text = texts[(date, float(row["error_pct"]), int(row["pattern"]))]
        ref = by_key.loc[f"{date}_{strat}_e0_p0"]
        for variant in args.variants:
            t0 = time.process_time()
            with edited_predictions(variant):
                out = execute_run(text, f"{key}-{variant}", keep_mcap="none")
            if not out.ok:
                print(f"{key} {variant}: FAILED {out.reason}", file=sys.stderr)
                continue
            k = out.kpis
            d_e, d_d = k["ener_tot_kwh"] - ref["ener_tot_kwh"], k["disc_pct_pooled"] - ref["disc_pct_pooled"]
            rows.append({"key": key, "variant": variant, "error_pct": float(row["error_pct"]),
                         "ener_tot_kwh": k["ener_tot_kwh"], "disc_pct_pooled": k["disc_pct_pooled"],
                         "d_energy_kwh": d_e, "d_disc_pp": d_d, "robust": abs(d_e) <= 20.0 and abs(d_d) <= 5.0,
                         "campaign_disc_pct_pooled": float(row["disc_pct_pooled"]),
                         "cpu_s": time.process_time() - t0})
            print(f"{dt.datetime.now(dt.timezone.utc):%H:%M:%S} {key} {variant:>9}: dE {d_e:+7.2f} kWh, "
                  f"dD {d_d:+6.2f} pp (campaign dD {row['disc_pct_pooled'] - ref['disc_pct_pooled']:+6.2f})",
                  flush=True)
            pd.DataFrame(rows).to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
