"""Closed-loop MPC days through the real services (in-process runtime: the plant, the SPOT agents,
the occupancy and weather services and the logger, exactly as in a multi-process run), perfect
prediction: energy, discomfort, CPU and wall time per day, beside the figures of the previous
solver.

    python benchmarks/bench_mpc_days.py [--controllers mpc-ns,mpc-sa] [--days 2016-01-15,...]
                                        [--solver lp|legacy] [--json-out FILE]

Days: 2016-01-15, -12, -20 (winter, Kitchener-Waterloo 2016) and 2016-07-15, -12, -20 (summer,
Chicago O'Hare TMY3): the two reference days and two more weekdays per season of the bundled
weather. Occupancy: the bundled pool, seed 42 (as deploy/scenarios/*-mpc-sa.toml).

Columns:
* CPU s: process CPU (user + system, children included) of the whole in-process day, runtime
  and MPC together; "MPC CPU s": the controller's decisions alone (sum of the CPU times on the
  diagnostics topic diag/controller), so CPU - MPC CPU is the runtime's share;
* per decision: median and p95 of the MPC's CPU ms, LPs and simplex iterations per decision
  (from the command notes); "skip": final polishes not solved because their answer was known,
  "cert": trust-region LPs the stopping certificate made unnecessary (both from the diagnostics
  topic; the command note's "(N certified)" counts the two together);
* "prev": the previous solver (``--solver legacy``) on the same day with today's inputs
  (benchmarks/data/mpc_days_baseline.json "rows", measured at de96623 with this harness; the
  figures of commit 209d174, before the bundled occupancy got its 20-min hold, are kept there as
  "rows_209d174"; machine shared, so its CPU figures carry load noise). Energy difference in %,
  discomfort difference in points.

The machine may be shared: CPU time is the primary figure, wall time is beside it.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import tempfile
import time
from pathlib import Path

import msgpack
import numpy as np

from thermalsim.metrics.kpis import compute_kpis
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import scenario_from_text

BASELINE = Path(__file__).parent / "data" / "mpc_days_baseline.json"
DAYS = (("winter", "2016-01-15", "kitchener-waterloo-2016-01"), ("winter", "2016-01-12", "kitchener-waterloo-2016-01"),
        ("winter", "2016-01-20", "kitchener-waterloo-2016-01"), ("summer", "2016-07-15", "chicago-ohare-tmy3"),
        ("summer", "2016-07-12", "chicago-ohare-tmy3"), ("summer", "2016-07-20", "chicago-ohare-tmy3"))
TEMPLATE = """[run]
name = "bench-{season}-{date}-{ctrl}"
start_date = {date}
seed = 42
season = "{season}"
[weather]
source = "{weather}"
[occupancy]
source = "bundled"
[controller]
kind = "{ctrl}"
[controller.options]
{options}
[spot]
enabled = {spot}
"""
NOTE_COUNTS = re.compile(r"(\d+) LP(?: \((\d+) certified\))?(?:, (\d+) simplex it)?")
#: the split of the LPs not solved, on the diagnostics topic (the note's "(N certified)" counts both kinds)
DIAG_SKIPPED = re.compile(r"LPs not solved: (\d+) polish skipped, (\d+) certified")


def cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def scenario_text(season: str, date: str, weather: str, ctrl: str, options: str = "") -> str:
    return TEMPLATE.format(season=season, date=date, weather=weather, ctrl=ctrl, options=options,
                           spot=str(ctrl == "mpc-sa").lower())


def run_day(season: str, date: str, weather: str, ctrl: str, options: str, tmp: Path) -> dict:
    """One in-process day: KPIs, timings, per-decision counts."""
    sc = scenario_from_text(scenario_text(season, date, weather, ctrl, options), tmp / f"{season}-{date}-{ctrl}.toml")
    c0, w0 = cpu_s(), time.perf_counter()
    path = run_inprocess(sc, tmp / f"{season}-{date}-{ctrl}.mcap", progress=False)
    cpu, wall = cpu_s() - c0, time.perf_counter() - w0
    run = load_run(path)
    k = compute_kpis(run)
    mpc_cpu, mpc_wall, lps, simplex, certified, skipped = [], [], [], [], [], []
    for m in read_recording(path)[0]:
        if m.topic.endswith("/diag/controller"):
            d = msgpack.unpackb(m.data)
            mpc_cpu.append(d["cpu_ms"])
            mpc_wall.append(d["wall_ms"])
            split = DIAG_SKIPPED.search(d.get("detail", ""))
            if split:
                skipped.append(int(split.group(1)))
                certified.append(int(split.group(2)))
        elif m.topic.endswith("/control/ahu"):
            hit = NOTE_COUNTS.search(msgpack.unpackb(m.data)["note"])
            if hit:
                lps.append(int(hit.group(1)))
                simplex.append(int(hit.group(3) or 0))
    statuses = [s for _, s, _ in run.controller_status]
    return dict(season=season, date=date, controller=ctrl, energy_kwh=k["ener_tot_kwh"], disc_pct=k["disc_pct_pooled"],
                disc_tol_pct=k["disc_pct_pooled_tol001"], fallbacks=sum(s.startswith("fallback") for s in statuses),
                guard=int(k["ctrl_wallclock_guard_n"]), n=len(statuses), cpu_s=cpu, wall_s=wall,
                mpc_cpu_s=sum(mpc_cpu) / 1e3, mpc_wall_s=sum(mpc_wall) / 1e3,
                mpc_cpu_median_ms=float(np.median(mpc_cpu)) if mpc_cpu else float("nan"),
                mpc_cpu_p95_ms=float(np.percentile(mpc_cpu, 95)) if mpc_cpu else float("nan"),
                lps_per_decision=float(np.mean(lps)) if lps else float("nan"),
                certified_per_decision=float(np.mean(certified)) if certified else float("nan"),
                polish_skipped_per_decision=float(np.mean(skipped)) if skipped else float("nan"),
                simplex_per_decision=float(np.mean(simplex)) if simplex else float("nan"),
                loadavg=os.getloadavg()[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controllers", default="mpc-ns,mpc-sa")
    ap.add_argument("--days", default="", help="comma-separated dates (default: all six)")
    ap.add_argument("--solver", default="lp", choices=("lp", "legacy"), help="scp_solver option")
    ap.add_argument("--options", default="", help="extra [controller.options] TOML lines, ';'-separated")
    ap.add_argument("--json-out", default="", help="also write the rows as JSON")
    args = ap.parse_args()
    base = {(r["date"], r["controller"]): r for r in json.loads(BASELINE.read_text())["rows"]} if BASELINE.exists() else {}
    dates = set(filter(None, args.days.split(",")))
    options = "\n".join([f'scp_solver = "{args.solver}"', *filter(None, args.options.split(";"))])
    rows = []
    hdr = (f"{'season':<7}{'date':<11}{'ctrl':<7}{'kWh':>8}{'D%':>6}{'D%tol':>6}{'fb':>3}{'grd':>4}"
           f"{'CPU s':>7}{'wall s':>7}{'MPC CPU s':>10}{'med ms':>8}{'p95 ms':>8}{'LP/dec':>7}{'skip':>5}{'cert':>5}{'splx':>6}"
           f" | {'prev kWh':>9}{'dE %':>7}{'prev D%':>8}{'dD pt':>7}{'prev CPU s':>11}{'prev MPC s':>11}{'prev med':>9}")
    print(f"machine load at start: {os.getloadavg()[0]:.1f} (2 cores; shared machine: CPU time is the primary figure)")
    print(hdr)
    with tempfile.TemporaryDirectory() as tmp:
        for season, date, weather in DAYS:
            if dates and date not in dates:
                continue
            for ctrl in args.controllers.split(","):
                r = run_day(season, date, weather, ctrl, options, Path(tmp))
                b = base.get((date, ctrl))
                r["baseline"] = b
                rows.append(r)
                line = (f"{season:<7}{date:<11}{ctrl:<7}{r['energy_kwh']:>8.3f}{r['disc_pct']:>6.2f}{r['disc_tol_pct']:>6.2f}"
                        f"{r['fallbacks']:>3d}{r['guard']:>4d}{r['cpu_s']:>7.2f}{r['wall_s']:>7.2f}{r['mpc_cpu_s']:>10.2f}"
                        f"{r['mpc_cpu_median_ms']:>8.1f}{r['mpc_cpu_p95_ms']:>8.1f}{r['lps_per_decision']:>7.2f}"
                        f"{r['polish_skipped_per_decision']:>5.2f}{r['certified_per_decision']:>5.2f}"
                        f"{r['simplex_per_decision']:>6.0f}")
                if b:
                    de = 100.0 * (r["energy_kwh"] - b["energy_kwh"]) / b["energy_kwh"]
                    line += (f" | {b['energy_kwh']:>9.3f}{de:>+7.2f}{b['disc_pct']:>8.2f}{r['disc_pct'] - b['disc_pct']:>+7.2f}"
                             f"{b['cpu_s']:>11.1f}{b['mpc_cpu_s']:>11.1f}{b['mpc_cpu_median_ms']:>9.1f}")
                print(line, flush=True)
    if rows:
        cpu = [r["cpu_s"] for r in rows]
        mpc = [r["mpc_cpu_s"] for r in rows]
        print(f"\nper day: CPU {min(cpu):.2f}..{max(cpu):.2f} s (MPC {min(mpc):.2f}..{max(mpc):.2f} s, runtime "
              f"{min(c - m for c, m in zip(cpu, mpc)):.2f}..{max(c - m for c, m in zip(cpu, mpc)):.2f} s)")
        with_b = [r for r in rows if r["baseline"]]
        if with_b:
            de = [100.0 * (r["energy_kwh"] - r["baseline"]["energy_kwh"]) / r["baseline"]["energy_kwh"] for r in with_b]
            dd = [r["disc_pct"] - r["baseline"]["disc_pct"] for r in with_b]
            print(f"against the previous solver: energy {min(de):+.2f} .. {max(de):+.2f} %, discomfort "
                  f"{min(dd):+.3f} .. {max(dd):+.3f} points; CPU per day "
                  f"{np.mean([r['baseline']['cpu_s'] for r in with_b]) / np.mean([r['cpu_s'] for r in with_b]):.1f}x less "
                  f"(MPC alone {np.mean([r['baseline']['mpc_cpu_s'] for r in with_b]) / np.mean([r['mpc_cpu_s'] for r in with_b]):.1f}x)")
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    main()
