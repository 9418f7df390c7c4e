"""Closed-loop MPC days through the real services (in-process; identical to multi-process):
energy, discomfort, fallbacks, slack and wall time per strategy and season, with the three
schedule baselines. Perfect prediction, 2016-01-15 (winter, Kitchener-Waterloo) and
2016-07-15 (summer, TMY3 Chicago).

    python benchmarks/bench_mpc_days.py [--controllers mpc-ns,mpc-sa,schedule,...]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from thermalsim.metrics.kpis import compute_kpis
from thermalsim.recording.reader import load_run
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import scenario_from_text

TEMPLATE = """
[run]
name = "bench-{season}-{ctrl}"
start_date = {date}
seed = 42
season = "{season}"
[weather]
source = "{weather}"
[occupancy]
source = "bundled"
[controller]
kind = "{ctrl}"
[spot]
enabled = {spot}
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controllers", default="schedule,schedule-original,schedule-setback,mpc-ns,mpc-sa")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for season, date, weather in (("winter", "2016-01-15", "kitchener-waterloo-2016-01"),
                                      ("summer", "2016-07-15", "chicago-ohare-tmy3")):
            for ctrl in args.controllers.split(","):
                text = TEMPLATE.format(season=season, ctrl=ctrl, date=date, weather=weather,
                                       spot=str(ctrl == "mpc-sa").lower())
                sc = scenario_from_text(text, Path(tmp) / f"{season}-{ctrl}.toml")
                t0 = time.perf_counter()
                run = load_run(run_inprocess(sc, Path(tmp) / f"{season}-{ctrl}.mcap", progress=False))
                wall = time.perf_counter() - t0
                k = compute_kpis(run)
                fallbacks = sum(1 for _, s, _ in run.controller_status if s != "ok")
                slack = max((x for _, _, x in run.controller_status), default=0.0)
                rows.append((season, ctrl + ("+spot" if sc.spot_enabled else ""), k["ener_tot_kwh"],
                             k["disc_pct_pooled"], k["disc_pct_pooled_tol001"], fallbacks, slack, wall,
                             float(run.t_un_c.min())))
    print(f"{'season':<7}{'strategy':<18}{'kWh':>8}{'D%':>8}{'D%>0.01K':>10}{'fallbacks':>10}{'max slack K':>12}"
          f"{'wall s':>8}{'min T_un':>9}")
    for r in rows:
        print(f"{r[0]:<7}{r[1]:<18}{r[2]:>8.2f}{r[3]:>8.2f}{r[4]:>10.2f}{r[5]:>10d}{r[6]:>12.2e}{r[7]:>8.1f}{r[8]:>9.2f}")


if __name__ == "__main__":
    main()
