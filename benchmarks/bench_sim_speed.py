"""Simulated days per wall-second for one day, in-process vs multi-process (11 OS processes).

Both measured in this process, one after the other, on the same scenario (schedule control,
SPOT on: the cheapest controller, so the figure is the co-simulation overhead itself).

    python benchmarks/bench_sim_speed.py [--scenario winter-day] [--repeat 2]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from thermalsim.deploy.launch import Launcher
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenario", default="winter-day")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    days = sc.n_ticks * 30 / 86400
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("in-process", "multi-process"):
            times = []
            for i in range(args.repeat):
                out = Path(tmp) / f"{mode}-{i}"
                t0 = time.perf_counter()
                if mode == "in-process":
                    run_inprocess(sc, out / "run.mcap", progress=False)
                else:
                    res = Launcher(sc, sc.path, out, progress=False).run()
                    assert res.exit_code == 0, res.message
                times.append(time.perf_counter() - t0)
            rows.append((mode, statistics.median(times), min(times)))
    print(f"scenario {sc.name}: {sc.n_ticks} ticks ({days:.2f} simulated days), controller {sc.controller}, "
          f"{len(sc.rooms)} rooms, SPOT {'on' if sc.spot_enabled else 'off'}")
    print(f"{'mode':<15}{'median wall s':>15}{'sim-days/wall-s':>18}{'ticks/s':>10}")
    for mode, med, _best in rows:
        print(f"{mode:<15}{med:>15.2f}{days / med:>18.4f}{sc.n_ticks / med:>10.0f}")
    print(f"multi-process / in-process wall-time ratio: {rows[1][1] / rows[0][1]:.2f}")


if __name__ == "__main__":
    main()
