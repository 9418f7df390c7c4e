"""Record MPC instances (the problem of one decision + the warm start it used) from real runs.

    python benchmarks/mpc_harness/make_instances.py --out DIR [--every 6] [--days 2016-01-15,2016-07-15]
                                                    [--controllers mpc-ns,mpc-sa] [--options 'k = v;...']

Each day runs through the in-process runtime (the real plant, SPOT agents, occupancy and weather
services and logger; bench_mpc_days.py's scenarios), and every ``--every``-th decision of the MPC
is saved as ``<season>-<ns|sa>-<date>-<HHMM>.json`` with its warm start (the previous plan
shifted) in ``meta["warm_plan"]``. The controller is the installed one; the recorder only wraps
its ``decide`` in this process.

The 40 instances of tests/mpc/instances were recorded earlier, from a 30-s test loop that has
since been replaced by this tool (docs/mpc.md §4); their IPOPT reference is
tests/mpc/ipopt_reference.json (make_ipopt_reference.py).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_mpc_days import DAYS, scenario_text  # noqa: E402

from thermalsim.control.mpc import controller as mpc_controller  # noqa: E402
from thermalsim.runtime.inprocess import run_inprocess  # noqa: E402
from thermalsim.scenario import scenario_from_text  # noqa: E402


def record_day(season: str, date: str, weather: str, ctrl: str, options: str, out: Path, every: int) -> int:
    """Run one day and save every ``every``-th decision; returns the number saved."""
    saved = 0
    original = mpc_controller.MpcController.decide

    def decide(self, obs):  # noqa: ANN001 - wraps the controller's own method
        nonlocal saved
        decision = original(self, obs)
        k = obs.tick // self.context.decision_period_ticks
        if k % every == 0:
            pb, warm = self.last_problem, self.last_warm
            if warm is not None:
                pb.meta["warm_plan"] = {"flow_m3_s": np.asarray(warm.flow_m3_s).tolist(),
                                        "supply_temp_c": np.asarray(warm.supply_temp_c).tolist(),
                                        "heater_duty": np.asarray(warm.heater_duty).tolist()}
            pb.name = f"{season}-{ctrl.split('-')[1]}-{date}-{obs.local_time:%H%M}"
            pb.save(out / f"{pb.name}.json")
            saved += 1
        return decision

    mpc_controller.MpcController.decide = decide
    try:
        sc = scenario_from_text(scenario_text(season, date, weather, ctrl, options))
        with tempfile.TemporaryDirectory() as tmp:
            run_inprocess(sc, Path(tmp) / "run.mcap", progress=False)
    finally:
        mpc_controller.MpcController.decide = original
    return saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--every", type=int, default=6, help="save every N-th decision (6 = hourly)")
    ap.add_argument("--days", default="2016-01-15,2016-07-15")
    ap.add_argument("--controllers", default="mpc-ns,mpc-sa")
    ap.add_argument("--options", default="", help="[controller.options] TOML lines, ';'-separated")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    days = set(args.days.split(","))
    options = "\n".join(filter(None, args.options.split(";")))
    for season, date, weather in DAYS:
        if date not in days:
            continue
        for ctrl in args.controllers.split(","):
            n = record_day(season, date, weather, ctrl, options, out, args.every)
            print(f"{season} {date} {ctrl}: {n} instances", flush=True)


if __name__ == "__main__":
    main()
