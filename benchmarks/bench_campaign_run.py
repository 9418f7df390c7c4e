"""CPU of one campaign run, split into simulation and report, for the lean path and the old one.

All in this process, warm (one untimed run first, so imports and the occupancy cache are not
counted), on one campaign run of the quick winter campaign (a non-MPC strategy by default):

* ``sim only``: ``run_inprocess`` alone (the runtime's cost; not this benchmark's subject);
* ``lean``: what ``thermalsim sweep`` does now: ``run_inprocess`` with the streaming KPI
  observer, then the kpis.json document (no read-back, no plot);
* ``replay report``: the previous path: ``run_inprocess``, then ``load_run`` of the MCAP and
  the full analyser report (timeseries.csv, plot.png, kpis.json).

Reported: process CPU time (this process; the runs have no children) and wall time, median of
``--repeat``; the lean overhead over the simulation and the ratio old / lean.

    python benchmarks/bench_campaign_run.py [--strategy schedule] [--repeat 3]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    from importlib import resources

    from thermalsim.analysis.report import kpis_document, report
    from thermalsim.campaign.plan import load_campaign
    from thermalsim.campaign.runner import streaming_kpis_for
    from thermalsim.recording.reader import load_run
    from thermalsim.runtime.inprocess import run_inprocess
    from thermalsim.scenario import scenario_from_text

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--strategy", default="schedule")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    c = load_campaign(resources.files("thermalsim.deploy") / "campaigns" / "quick-winter.toml")
    spec = next(r for r in c.runs if r.strategy == args.strategy)
    sc = scenario_from_text(c.scenario_text(spec), "<bench>")

    def sim_only(out: Path) -> None:
        run_inprocess(sc, out / "run.mcap", progress=False)

    def lean(out: Path) -> None:
        stream = streaming_kpis_for(sc)
        run_inprocess(sc, out / "run.mcap", progress=False, observers=[stream])
        kpis_document(stream.finish(), sc.run_id, stream.complete())

    def replay_report(out: Path) -> None:
        mcap = run_inprocess(sc, out / "run.mcap", progress=False)
        report(load_run(mcap), out)

    results: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        lean(Path(tmp) / "warm")
        replay_report(Path(tmp) / "warm2")
        for name, fn in (("sim only", sim_only), ("lean", lean), ("replay report", replay_report)):
            cpu, wall = [], []
            for i in range(args.repeat):
                out = Path(tmp) / f"{name}-{i}".replace(" ", "_")
                out.mkdir()
                c0, w0 = time.process_time(), time.perf_counter()
                fn(out)
                cpu.append(time.process_time() - c0)
                wall.append(time.perf_counter() - w0)
            results[name] = (statistics.median(cpu), statistics.median(wall))
    print(f"one campaign run: {spec.key} ({sc.n_ticks} ticks), median of {args.repeat}, warm")
    print(f"{'path':<15} {'CPU [s]':>8} {'wall [s]':>9}")
    for name, (cpu, wall) in results.items():
        print(f"{name:<15} {cpu:8.3f} {wall:9.3f}")
    sim, le, old = results["sim only"][0], results["lean"][0], results["replay report"][0]
    print(f"KPI/report part: lean {le - sim:+.3f} s CPU over the simulation, replay report {old - sim:+.3f} s; "
          f"old/lean {old / le:.2f}x")


if __name__ == "__main__":
    main()
