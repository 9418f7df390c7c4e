"""``thermalsim`` command line: run, replay, export-json, validate, cache, calibrate, sweep, claims.

Every command exits with a code of the one table in docs/exit-codes.md
(``thermalsim/exitcodes.py``) and prints errors as one line naming the file, line or field;
no Python traceback reaches the user (``--log-level DEBUG`` logs it for a bug report).
``--log-level`` is accepted before or after the command.
"""
from __future__ import annotations

import argparse
import errno
import json
import logging
import sys
from pathlib import Path
from typing import Any, Callable, TextIO

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.outputs import OutputError

log = logging.getLogger("thermalsim")

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


class IncompleteRecordingError(ValueError):
    """A recording that did not finish (truncated, aborted, interrupted) given without --allow-incomplete."""


def _print_kpis(kpis: dict, stream: TextIO | None = None) -> None:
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


def _incomplete_reason(run: object) -> str:
    n_ticks = int(getattr(run, "n_ticks", 0))
    planned = int(getattr(run, "metadata", {}).get("n_ticks", n_ticks))
    return f"it holds {n_ticks} of {planned} ticks and did not finish normally (truncated, aborted or interrupted)"


def _analyse(mcap: Path, out_dir: Path | None, *, allow_incomplete: bool = False) -> dict:
    import numpy as np

    from thermalsim.analysis import report
    from thermalsim.recording.reader import load_run

    run = load_run(mcap)
    if not run.complete and not allow_incomplete:
        raise IncompleteRecordingError(
            f"{mcap}: incomplete recording: {_incomplete_reason(run)}; metrics of a partial run are not "
            "comparable. Pass --allow-incomplete to analyse the recorded ticks anyway (kpis.json then says "
            "\"complete\": false)")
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
    if sc.bms_point_map is not None and args.in_process:
        raise ConfigError(sc.path, "bms", "a run against a building (BMS adapter) runs its services as processes; "
                                          "drop --in-process")
    if sc.paced and args.in_process:
        raise ConfigError(sc.path, "pacing.mode", "wall-clock pacing is a multi-process feature; drop --in-process")
    with _virtual_building(sc, out_dir):
        return _run_checked(sc, out_dir, args)


def _virtual_building(sc: "Any", out_dir: Path) -> "Any":
    """``[bms] virtual_building = true``: a virtual BACnet building on a free loopback port for
    the length of the run (its address reaches every service through THERMALSIM_BMS_ADDRESS)."""
    import contextlib

    if not sc.bms_virtual_building:
        return contextlib.nullcontext()
    from thermalsim.bms.virtual_process import virtual_building_process

    return virtual_building_process(sc, out_dir)


def _run_checked(sc: "Any", out_dir: Path, args: argparse.Namespace) -> int:
    from thermalsim.preflight import preflight

    # every check before anything starts: a bad input never spawns a process or leaves a file
    preflight(sc, out_dir, create_output=True, emit=log.info)
    scenario_path = str(Path(sc.path))
    if args.in_process:
        from thermalsim.runtime.inprocess import run_inprocess

        mcap = run_inprocess(sc, out_dir / f"{sc.run_id}.mcap", progress=not args.no_progress)
        code = 0
    else:
        from thermalsim.deploy.launch import Launcher

        res = Launcher(sc, scenario_path, out_dir, progress=not args.no_progress, log_level=args.log_level,
                       tls=True if args.tls else None).run()
        if res.exit_code != 0:
            print(f"run failed: {res.message}", file=sys.stderr)
            if res.recording:
                print(f"recording so far (incomplete): {res.recording}", file=sys.stderr)
            print(f"service logs: {out_dir / (sc.run_id + '.logs')}", file=sys.stderr)
            return res.exit_code
        if res.mcap_path is None:
            print("run failed: no recording was written", file=sys.stderr)
            return 1
        mcap, code = res.mcap_path, 0
        print(f"{len(res.processes)} processes, {res.wall_s:.1f} s wall")
    print(f"recording   {mcap}")
    kpis = _analyse(Path(mcap), None)
    print(f"scenario    {sc.name} ({sc.start_date}, {sc.season}, controller={sc.controller}, "
          f"spot={'on' if sc.spot_enabled else 'off'})")
    _print_kpis(kpis)
    return code


def cmd_replay(args: argparse.Namespace) -> int:
    mcap = Path(args.recording)
    kpis = _analyse(mcap, Path(args.out) if args.out else None, allow_incomplete=args.allow_incomplete)
    _print_kpis(kpis)
    if args.json:
        print(json.dumps(kpis, indent=2, sort_keys=True))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from thermalsim.recording.export import export_json_mcap

    res = export_json_mcap(args.recording, args.output, allow_incomplete=args.allow_incomplete)
    if not res.source_complete:
        print(f"WARNING: {args.recording} is an incomplete recording; exported the {res.n_messages} messages "
              "that could be read (the copy's 'export' metadata says source_complete=false)", file=sys.stderr)
    print(f"wrote {res.n_messages} JSON messages to {args.output}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from thermalsim.preflight import preflight
    from thermalsim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    out_dir = Path(args.out or sc.output_dir)
    print(f"scenario    {sc.path}")
    preflight(sc, out_dir, create_output=False, emit=print)
    print(f"{sc.path}: OK ({sc.days} day(s) from {sc.start_date}, {sc.n_ticks} ticks, {len(sc.rooms)} rooms, "
          f"controller {sc.controller}, occupancy error {sc.occupancy_error_pct:g} %)")
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    from thermalsim.cache import cache_dir, cache_entries, clear_cache, format_bytes

    root = cache_dir()
    if args.action == "path":
        print(root)
        return 0
    if args.action == "clear":
        n, size = clear_cache(root)
        print(f"removed {n} file(s), {format_bytes(size)}, from {root}")
        return 0
    entries = cache_entries(root)
    total = sum(e.size_bytes for e in entries)
    print(f"cache       {root}")
    print(f"size        {format_bytes(total)} ({total} bytes) in {len(entries)} file(s)"
          + ("" if entries else " (nothing cached yet)"))
    for e in entries[:10]:
        print(f"  {format_bytes(e.size_bytes):>9}  {e.path.relative_to(root)}")
    if len(entries) > 10:
        print(f"  ... and {len(entries) - 10} more")
    if entries:
        print("clear it with: thermalsim cache clear (everything in it is rebuilt on demand)")
    return 0


def cmd_virtual_building(args: argparse.Namespace) -> int:
    from thermalsim.bms.pointmap import load_point_map, resolve_point_map
    from thermalsim.bms.virtual import run_virtual_building
    from thermalsim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    ref = args.point_map or sc.bms_point_map
    if ref is None:
        raise ConfigError(sc.path, "bms.point_map", "no point map: give --point-map or set [bms] point_map")
    pm = load_point_map(resolve_point_map(ref, Path.cwd()) if args.point_map else Path(ref), sc.building)
    port = args.port if args.port is not None else int(pm.device.address.rpartition(":")[2])
    if not 0 < port < 65536:
        raise ConfigError(None, "--port", f"must be in 1..65535, got {port}")
    speed = args.speed if args.speed is not None else sc.pacing_speed
    if not speed > 0:
        raise ConfigError(None, "--speed", f"must be > 0, got {speed}")
    if not logging.getLogger().isEnabledFor(logging.INFO):
        logging.getLogger("thermalsim.virtual_building").setLevel(logging.INFO)
    return run_virtual_building(sc, pm, speed=speed, port=port)


def _log_level(text: str) -> str:
    level = text.upper()
    if level not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(LOG_LEVELS)}, got {text!r}")
    return level


def _version() -> str:
    from thermalsim import __version__

    return f"thermalsim {__version__}"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="thermalsim", description=(
        "ThermalSim: building-HVAC co-simulation over Zenoh - occupancy prediction errors, MPC and "
        "personal comfort systems (after Jain et al., Energy Informatics 2018). Exit codes: docs/exit-codes.md."))
    p.add_argument("--version", action="version", version=_version(), help="print the version and exit")
    p.add_argument("--log-level", type=_log_level, default="WARNING",
                   help=f"logging level ({', '.join(LOG_LEVELS)}; default WARNING); also accepted after the command")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("run", help="run a scenario (every service its own process over Zenoh)",
                       description="Check the scenario and its data (as 'validate' does), then run it: every service "
                                   "its own OS process over Zenoh on loopback (default) or all in this process.")
    r.add_argument("scenario", help="scenario TOML path or bundled name (winter-day, summer-day, ...)")
    r.add_argument("--out", help="output folder (default: the scenario's [output] dir, 'runs')")
    r.add_argument("--in-process", action="store_true", help="run all services in this process (same results)")
    r.add_argument("--tls", action="store_true",
                   help="the router listens on TLS with a certificate made for the run (as [bus] tls = true; "
                        "docs/security.md)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("replay", help="re-analyse a recording (MCAP) into metrics, CSV and a plot")
    rp.add_argument("recording", help="the run's .mcap file")
    rp.add_argument("--out", help="folder for kpis.json, timeseries.csv and plot.png (default: next to the file)")
    rp.add_argument("--json", action="store_true", help="also print every KPI as JSON")
    rp.add_argument("--allow-incomplete", action="store_true",
                    help="analyse a truncated, aborted or interrupted recording (default: refuse, exit 2)")
    rp.set_defaults(func=cmd_replay)

    e = sub.add_parser("export-json", help="copy a recording as JSON-encoded MCAP (Foxglove/Lichtblick)")
    e.add_argument("recording", help="the run's .mcap file (msgpack messages)")
    e.add_argument("output", help="the .mcap file to write (JSON messages); written atomically")
    e.add_argument("--allow-incomplete", action="store_true",
                   help="export what can be read of a truncated or aborted recording (default: refuse, exit 2)")
    e.set_defaults(func=cmd_export)

    v = sub.add_parser("validate", help="check a scenario and its inputs without running (everything run checks first)",
                       description="Load the scenario and check everything 'run' would fail on, without starting "
                                   "anything: output folder, weather coverage, the occupancy source and the "
                                   "candidates for the injected error (per error level: how many days have enough, "
                                   "and why not), and the controller options.")
    v.add_argument("scenario", help="scenario TOML path or bundled name")
    v.add_argument("--out", help="output folder the run would use (default: the scenario's [output] dir)")
    v.set_defaults(func=cmd_validate)

    c = sub.add_parser("cache", help="show the size of the on-disk cache (error matrices) or clear it",
                       description="The cache (~/.cache/thermalsim, or $THERMALSIM_CACHE_DIR / $XDG_CACHE_HOME) holds "
                                   "error matrices of occupancy pools; everything in it is rebuilt on demand.")
    c.add_argument("action", nargs="?", choices=("info", "clear", "path"), default="info",
                   help="info (default): size and largest files; clear: delete everything; path: print the folder")
    c.set_defaults(func=cmd_cache)

    vb = sub.add_parser("virtual-building", help="serve a virtual BACnet/IP building (tests and demos of the BMS adapter)",
                        description="A real BACnet/IP device (bacpypes3) on 127.0.0.1 whose objects are the scenario's "
                                    "point map, backed by the plant model stepping on the wall clock at the pacing "
                                    "speed. It waits until its clock point is written (the adapter does it at tick 0). "
                                    "Stop it with Ctrl-C. See docs/bms.md.")
    vb.add_argument("scenario", help="scenario TOML path or bundled name (its [bms] point_map, [pacing] speed, data)")
    vb.add_argument("--point-map", help="point map TOML (default: the scenario's [bms] point_map)")
    vb.add_argument("--port", type=int, help="UDP port (default: the point map's device address port)")
    vb.add_argument("--speed", type=float, help="simulated seconds per wall second (default: the scenario's "
                                                "[pacing] speed)")
    vb.set_defaults(func=cmd_virtual_building)

    from thermalsim.calibrate.cli import add_parser as add_calibrate
    from thermalsim.campaign.cli import add_parser as add_sweep

    add_calibrate(sub)
    add_sweep(sub)
    for sp in sub.choices.values():
        sp.add_argument("--log-level", type=_log_level, default=argparse.SUPPRESS,
                        help=f"logging level ({', '.join(LOG_LEVELS)}; default WARNING)")
    return p


def _error(message: str, code: ExitCode) -> int:
    print(f"error: {message}", file=sys.stderr)
    return int(code)


def _handled(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a command; every exception becomes one line on stderr and a code of the table."""
    from thermalsim.bms.bacnet import DeviceUnreachable
    from thermalsim.occupancy.injection import NoCandidateError

    try:
        return int(func(args) or 0)
    except DeviceUnreachable as exc:           # a BACnet device that does not answer (docs/bms.md)
        return _error(str(exc), ExitCode.PEER_LOST)
    except OutputError as exc:                 # disk full, unwritable folder: names the path
        return _error(str(exc), ExitCode.OUTPUT_ERROR)
    except ConfigError as exc:
        return _error(str(exc), ExitCode.BAD_INPUT)
    except NoCandidateError as exc:
        return _error(f"occupancy error injection: {exc}", ExitCode.BAD_INPUT)
    except (ValueError, LookupError) as exc:   # data errors (weather gaps, occupancy files, recordings, ...)
        return _error(str(exc), ExitCode.BAD_INPUT)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        name = exc.filename or ""
        return _error(f"{name}: {exc.strerror or exc}" if name else str(exc), ExitCode.BAD_INPUT)
    except OSError as exc:
        if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT):
            return _error(f"{exc.filename or ''}: {exc.strerror}", ExitCode.OUTPUT_ERROR)
        log.debug("OS error", exc_info=True)
        return _error(f"{type(exc).__name__}: {exc}", ExitCode.FAULT)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return int(ExitCode.INTERRUPTED)
    except Exception as exc:  # noqa: BLE001 - the last line of defence: a bug, reported without a traceback
        log.debug("internal error", exc_info=True)
        return _error(f"internal error ({type(exc).__name__}: {exc}); rerun with --log-level DEBUG for the "
                      "traceback and report it", ExitCode.FAULT)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level, logging.WARNING),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return _handled(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
