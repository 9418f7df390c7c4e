"""Which rooms' error windows make two levels differ? Offline draws with levels mixed by data set.

For every date of a campaign folder, each room's prediction is drawn uniformly from the error
window of its actual string (as the injector does, docs/occupancy.md §6), but the level of
the window is chosen per data set of the actual string: e.g. the rooms whose actual day is a
UCI string at 15 %, the Arup ones at 20 %. The printed table gives the mean occupied
room-hours with no room of the zone predicted occupied (thermalsim.occupancy.features.
zone_features), over dates and draws, for every combination. No simulation. Usage::

    python tools/error_level_mix.py docs/results/paper/winter --levels 15 20 --draws 2000
"""
from __future__ import annotations

import argparse
import datetime as dt
import itertools
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder")
    ap.add_argument("--levels", nargs=2, type=float, default=[15.0, 20.0])
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--strategy", default="mpc-ns", help="any forecast-reading strategy of the plan (scenario only)")
    ap.add_argument("--campaign")
    args = ap.parse_args(argv)

    from thermalsim.campaign.errors import _campaign_for, controller_views, load_folder, zone_draws
    from thermalsim.campaign.plan import RunSpec
    from thermalsim.occupancy.features import source_family
    from thermalsim.occupancy.injection import candidates, selection_rng
    from thermalsim.occupancy.setup import PoolMemo, scenario_assignment, scenario_pool
    from thermalsim.scenario import scenario_from_text

    folder = Path(args.folder)
    table, manifest, _ = load_folder(folder)
    c = _campaign_for(folder, manifest, args.campaign)
    memo = PoolMemo()
    views = None
    results: dict[tuple[tuple[str, float], ...], list[float]] = {}
    for date in sorted(table["date"].unique()):
        sc = scenario_from_text(c.scenario_text(RunSpec(dt.date.fromisoformat(str(date)), args.strategy,
                                                        args.levels[0], 0)))
        sp = scenario_pool(sc, memo=memo)
        views = controller_views(sp.pool.bits) if views is None else views
        asg = scenario_assignment(sc, sp)
        actual = {p.room: p.actual_index for p in asg.picks if p.day == 0}
        fam = {r: source_family(sp.pool.days[i].source) for r, i in actual.items()}
        families = sorted(set(fam.values()))
        zones = {z.id: tuple(z.room_ids) for z in sc.building.zones}
        for combo in itertools.product(args.levels, repeat=len(families)):
            level_of = dict(zip(families, combo))
            cand = {r: candidates(sp.pool.distances[i], level_of[fam[r]], sc.occupancy_tolerance_pct, exclude=(i,))
                    for r, i in actual.items()}
            rng = selection_rng(sc.seed, 0, "zone-mix/" + "/".join(f"{f}={e:g}" for f, e in level_of.items()), 0.0)
            d = zone_draws(sp.pool.bits, views, actual, cand, zones, args.draws, rng)
            results.setdefault(tuple(sorted(level_of.items())), []).append(float(d.mean()))
    every = sorted({f for key in results for f, _ in key})
    print("| " + " | ".join(f"{f} rooms at" for f in every) + " | dates | zone uncovered [room-h] |")
    print("|" + "---|" * (len(every) + 2))
    for key, vals in sorted(results.items(), key=lambda kv: (len(kv[0]) != len(every), kv[0])):
        level_of = dict(key)
        cells = [f"{level_of[f]:g} %" if f in level_of else "(none that day)" for f in every]
        print("| " + " | ".join(cells) + f" | {len(vals)} | {np.mean(vals):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
