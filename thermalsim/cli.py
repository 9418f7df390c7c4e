"""``thermalsim`` command line: run, replay, export, validate, calibrate, sweep."""
from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.outputs import OutputError

log = logging.getLogger("thermalsim")


def _print_kpis(kpis: dict, stream=None) -> None:
    stream = stream or sys.stdout
    def g(key: str) -> str:
        v = kpis.get(key)
        return "n/a" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))
    print(f"energy      {g('ener_tot_kwh')} kWh", file=stream)
    print(f"discomfort  {g('disc_pct_pooled')} % of occupied samples (pooled; "
          f"{g('disc_pct_pooled_tol001')} % beyond 0.01 K)", file=stream)
    rooms = sorted(k[len("disc_pct_"):] for k in kpis
                   if k.startswith("disc_pct_") and not any(t in k for t in ("pooled", "_tol", "_iso", "_day")))
    if rooms:
        print("  per room  " + ", ".join(f"{r} {g('disc_pct_' + r)}" for r in rooms), file=stream)


def _analyse(mcap: Path, out_dir: Path | None) -> dict:
    import numpy as np

    from thermalsim.analysis import report
    from thermalsim.recording.reader import load_run

    run = load_run(mcap)
    target = out_dir or mcap.with_suffix("")
    kpis = report(run, target)
    if run.predicted_occupied is not None and run.n_ticks:
        # the injected occupancy error, recomputed from the recording alone (paper §4.2:
        # normalised Hamming distance between the actual and the predicted 30-s strings)
        err = (run.predicted_occupied != run.occupied).mean(axis=0) * 100.0
        print("prediction error (recomputed from the recording) "
              + ", ".join(f"{r} {e:.2f} %" for r, e in zip(run.room_ids, err)) + f"; mean {np.mean(err):.2f} %")
    if not run.complete:
        print(f"WARNING: {mcap} is an incomplete recording; metrics cover {run.n_ticks} ticks only", file=sys.stderr)
    return kpis


def cmd_run(args: argparse.Namespace) -> int:
    from thermalsim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    out_dir = Path(args.out or sc.output_dir)
    scenario_path = str(Path(sc.path))
    if args.in_process:
        from thermalsim.runtime.inprocess import run_inprocess

        mcap = run_inprocess(sc, out_dir / f"{sc.run_id}.mcap", progress=not args.no_progress)
        code, procs = 0, 1
    else:
        from thermalsim.deploy.launch import Launcher, validate_inputs

        validate_inputs(sc)
        res = Launcher(sc, scenario_path, out_dir, progress=not args.no_progress, log_level=args.log_level).run()
        if res.exit_code != 0:
            print(f"run failed: {res.message}", file=sys.stderr)
            if res.mcap_path:
                print(f"partial recording: {res.mcap_path}", file=sys.stderr)
            return res.exit_code
        mcap, code, procs = res.mcap_path, 0, len(res.processes)
        print(f"{procs} processes, {res.wall_s:.1f} s wall")
    print(f"recording   {mcap}")
    kpis = _analyse(Path(mcap), None)
    print(f"scenario    {sc.name} ({sc.start_date}, {sc.season}, controller={sc.controller}, "
          f"spot={'on' if sc.spot_enabled else 'off'})")
    _print_kpis(kpis)
    return code


def cmd_replay(args: argparse.Namespace) -> int:
    mcap = Path(args.recording)
    kpis = _analyse(mcap, Path(args.out) if args.out else None)
    _print_kpis(kpis)
    if args.json:
        print(json.dumps(kpis, indent=2, sort_keys=True))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from thermalsim.recording.export import export_json_mcap

    n = export_json_mcap(args.recording, args.output)
    print(f"wrote {n} JSON messages to {args.output}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from thermalsim.deploy.launch import validate_inputs
    from thermalsim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    validate_inputs(sc)
    print(f"{sc.path}: OK ({sc.days} day(s) from {sc.start_date}, {sc.n_ticks} ticks, {len(sc.rooms)} rooms, "
          f"controller {sc.controller})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="thermalsim", description=(
        "ThermalSim: building-HVAC co-simulation over Zenoh - occupancy prediction errors, MPC and "
        "personal comfort systems (after Jain et al., Energy Informatics 2018)."))
    p.add_argument("--log-level", default="WARNING", help="logging level of this command (default WARNING)")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scenario (every service its own process over Zenoh)")
    r.add_argument("scenario", help="scenario TOML path or bundled name (winter-day, summer-day, ...)")
    r.add_argument("--out", help="output folder (default: the scenario's [output] dir, 'runs')")
    r.add_argument("--in-process", action="store_true", help="run all services in this process (same results)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("replay", help="re-analyse a recording (MCAP) into metrics, CSV and a plot")
    rp.add_argument("recording")
    rp.add_argument("--out", help="folder for kpis.json, timeseries.csv and plot.png (default: next to the file)")
    rp.add_argument("--json", action="store_true", help="also print every KPI as JSON")
    rp.set_defaults(func=cmd_replay)

    e = sub.add_parser("export-json", help="copy a recording as JSON-encoded MCAP (Foxglove/Lichtblick)")
    e.add_argument("recording")
    e.add_argument("output")
    e.set_defaults(func=cmd_export)

    v = sub.add_parser("validate", help="check a scenario and its inputs (weather coverage, occupancy) without running")
    v.add_argument("scenario")
    v.set_defaults(func=cmd_validate)

    try:
        from thermalsim.calibrate.cli import add_parser as add_calibrate
    except ImportError:  # pragma: no cover - calibrate is part of the package
        add_calibrate = None
    if add_calibrate is not None:
        add_calibrate(sub)
    try:
        from thermalsim.campaign.cli import add_parser as add_sweep
    except ImportError:
        add_sweep = None
    if add_sweep is not None:
        add_sweep(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level.upper(), logging.WARNING),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        return int(args.func(args) or 0)
    except OutputError as exc:                 # disk full, unwritable folder: names the path
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.OUTPUT_ERROR
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except (ValueError, LookupError) as exc:   # data errors (weather gaps, occupancy files, no candidate, ...)
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
