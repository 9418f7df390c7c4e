"""``thermalsim calibrate``: fit the thermal model to measured room data and validate it.

Wired into ``thermalsim/cli.py`` through :func:`add_parser`; also runnable as
``python -m thermalsim.calibrate`` (see ``__main__.py``). Without ``--mapping`` or ``--csv``
it calibrates the bundled worked example (buildingsysid-room.csv).
"""
from __future__ import annotations

import argparse
import logging
import shlex
import sys
import tomllib
from pathlib import Path
from typing import Any

from thermalsim.calibrate.errors import CalibrationDataError
from thermalsim.exitcodes import ExitCode
from thermalsim.outputs import OutputError
from thermalsim.calibrate.mapping import (
    EXAMPLE_MAPPING,
    HEATING_KINDS,
    CsvMapping,
    bundled_data_dir,
    mapping_from_dict,
    validate_bounds,
)
from thermalsim.calibrate.report import at_bound_notes, step_label
from thermalsim.calibrate.pipeline import CalibrationOptions, run_calibration

log = logging.getLogger(__name__)

#: mapping field -> the CLI flag that sets it (for error messages)
FIELD_FLAGS: dict[str, str] = {
    "csv.path": "--csv", "csv.timestamp_column": "--timestamp-col", "csv.time_step_s": "--time-step-s",
    "room_temperature": "--room-col", "room_temperature.column": "--room-col",
    "outdoor_temperature": "--outdoor-col", "outdoor_temperature.column": "--outdoor-col",
    "heating.kind": "--heating-kind", "heating.columns": "--heating-cols",
}


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``calibrate`` subcommand on an argparse subparsers object."""
    c = subparsers.add_parser(
        "calibrate", help="fit the room thermal model to measured data and report its accuracy",
        description="Fit the grey-box parameters of the single-region model (Eq. 1: C, alpha_ex, heating gain, "
                    "load Q, optional solar aperture) to a measured room series by free-run simulation error, "
                    "report leave-p-out cross-validated RMSE per day, parameter uncertainty and the "
                    "identifiability of the two-region parameters, and write a building TOML the plant loads. "
                    "Without --mapping/--csv: the bundled example buildingsysid-room.csv. See docs/calibration.md.")
    io = c.add_argument_group("input mapping (a TOML --mapping, or flags; flags override the mapping)")
    io.add_argument("--mapping", help="column-mapping TOML (format: docs/calibration.md)")
    io.add_argument("--csv", help="CSV file (overrides the mapping's csv.path)")
    io.add_argument("--timestamp-col", help="timestamp column (default: the first column; '' = the column with an "
                                            "empty header)")
    io.add_argument("--timestamp-format",
                    help="strptime format of the timestamps (default YYYY-MM-DD HH:MM[:SS], zero padding optional, "
                         "UTC offsets allowed)")
    io.add_argument("--timezone", help="the building's time zone (IANA name such as Europe/Brussels, or +01:00); "
                                       "timestamps with UTC offsets are converted to it (required if they carry any)")
    io.add_argument("--time-step-s", type=float,
                    help="sampling step of the file [s] (default: detected, the median timestamp step; a step finer "
                         "than the file's is refused)")
    io.add_argument("--resample-s", type=float, help="calibrate at this step [s] (block mean; multiple of the step)")
    io.add_argument("--encoding", help="file encoding (default utf-8)")
    io.add_argument("--delimiter", help="field separator (default ',')")
    io.add_argument("--room-col", help="indoor (room) temperature column")
    io.add_argument("--room-unit", default=None, help="degC | K | degF (default degC)")
    io.add_argument("--outdoor-col", help="outdoor temperature column")
    io.add_argument("--outdoor-unit", default=None, help="degC | K | degF (default degC)")
    io.add_argument("--heating-kind", choices=HEATING_KINDS, help="how the heating columns become heat")
    io.add_argument("--heating-cols", help="comma-separated heating column(s): supply,return | drive temps | power")
    io.add_argument("--heating-unit", help="degC | K | degF (temperatures) or W | kW (power)")
    io.add_argument("--solar-col", help="irradiance column for the solar extension")
    io.add_argument("--solar-unit", help="W/m2 | kW/m2 (default W/m2)")
    io.add_argument("--solar", action=argparse.BooleanOptionalAction, default=None,
                    help="switch the solar extension on/off (default: the mapping's solar.enabled)")
    io.add_argument("--occupancy-col", help="occupancy column (0/1 or fraction); without it O = 1")
    io.add_argument("--occupancy-unit", help="1 | %% (default 1)")
    m = c.add_argument_group("method")
    m.add_argument("-p", "--leave-out", dest="p", type=int, default=5, help="days left out per fold (default 5)")
    m.add_argument("--folds", type=int, default=30, help="random folds drawn (default 30; seeded)")
    m.add_argument("--exhaustive", action="store_true", help="use every C(n, p) fold (slow: 4368 for 16 days)")
    m.add_argument("--seed", type=int, default=0, help="seed of the fold subset and the bootstrap (default 0)")
    m.add_argument("--bootstrap", type=int, default=50, help="day-bootstrap refits (default 50; 0 = off)")
    m.add_argument("--plant-tau-s", type=float, default=30.0, help="plant tick the model is stepped at [s] (default 30)")
    m.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter fixed (repeatable); replaces the default anchor alpha_ex_kw_k=0.048")
    m.add_argument("--bound", action="append", default=[], metavar="NAME=LO:HI",
                   help="box bounds of a fitted parameter (repeatable; over the mapping's [bounds] and the defaults "
                        "in docs/calibration.md), e.g. alpha_ex_kw_k=0.001:5")
    m.add_argument("--no-anchor", action="store_true", help="fit every parameter (shows the scale non-identifiability)")
    m.add_argument("--no-two-region", action="store_true", help="skip the two-region identifiability analysis")
    m.add_argument("--sensor", choices=("t_un", "t_oc"), default="t_un",
                   help="two-region: the room sensor measures the room air t_un (default) or t_oc")
    m.add_argument("--no-compare-solar", action="store_true", help="do not cross-validate the solar-toggled variant")
    o = c.add_argument_group("output")
    o.add_argument("--out", default="runs/calibrate", help="output folder (default runs/calibrate)")
    o.add_argument("--room-id", default="room1", help="room id in the building TOML (default room1)")
    o.add_argument("--building-name", help="building name in the TOML (default calibrated-<csv stem>)")
    o.add_argument("--no-progress", action="store_true", help="no progress bars")
    c.set_defaults(func=run)
    return c


def _set(doc: dict[str, Any], table: str, key: str, value: Any) -> None:
    if value is not None:
        doc.setdefault(table, {})[key] = value


def build_mapping(args: argparse.Namespace) -> CsvMapping:
    """The mapping from --mapping (or the bundled example) with the flags applied."""
    flags_given = any(getattr(args, a, None) for a in ("csv", "room_col", "outdoor_col", "timestamp_col"))
    path: Path | None
    if args.mapping:
        path = Path(args.mapping)
    elif not flags_given:
        path = bundled_data_dir() / EXAMPLE_MAPPING
    else:
        path = None
    doc: dict[str, Any] = {}
    if path is not None:
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise CalibrationDataError(path, "", f"cannot read the mapping file: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise CalibrationDataError(path, "", f"TOML syntax error: {exc}") from None
    csv_path = None
    if args.csv:
        csv_path = str(Path(args.csv).resolve())
    _set(doc, "csv", "path", csv_path)
    _set(doc, "csv", "timestamp_column", args.timestamp_col)
    _set(doc, "csv", "timestamp_format", args.timestamp_format)
    _set(doc, "csv", "timezone", args.timezone)
    _set(doc, "csv", "time_step_s", args.time_step_s)
    _set(doc, "csv", "resample_s", args.resample_s)
    _set(doc, "csv", "encoding", args.encoding)
    _set(doc, "csv", "delimiter", args.delimiter)
    for table, col, unit in (("room_temperature", args.room_col, args.room_unit),
                             ("outdoor_temperature", args.outdoor_col, args.outdoor_unit)):
        default_unit = None if table in doc else "degC"
        _set(doc, table, "column", col)
        _set(doc, table, "unit", unit or (default_unit if col else None))
    if args.heating_kind or args.heating_cols:
        _set(doc, "heating", "kind", args.heating_kind or doc.get("heating", {}).get("kind"))
        if args.heating_cols:
            doc["heating"]["columns"] = [c.strip() for c in args.heating_cols.split(",") if c.strip()]
        if args.heating_kind and "unit" not in doc["heating"] and not args.heating_unit:
            doc["heating"]["unit"] = {"power": "kW", "none": "-"}.get(args.heating_kind, "degC")
    _set(doc, "heating", "unit", args.heating_unit)
    _set(doc, "solar", "column", args.solar_col)
    _set(doc, "solar", "unit", args.solar_unit)
    if args.solar is not None and "solar" in doc:
        doc["solar"]["enabled"] = bool(args.solar)
    _set(doc, "occupancy", "column", args.occupancy_col)
    _set(doc, "occupancy", "unit", args.occupancy_unit)
    source = str(path) if path is not None else "<command line>"
    try:
        m = mapping_from_dict(doc, source, base_dir=path.parent if path is not None else Path.cwd())
    except CalibrationDataError as exc:
        flag = FIELD_FLAGS.get(exc.column)
        if flag and path is None:
            raise CalibrationDataError(source, exc.column, f"{exc.reason}; give {flag} or --mapping",
                                       what="field") from None
        raise
    if args.solar and m.solar is None:
        raise CalibrationDataError(source, "solar.column", "--solar needs a solar column (--solar-col or [solar] in the "
                                   "mapping)", what="field")
    return m


def _parse_fixed(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        name, sep, value = it.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise CalibrationDataError("<command line>", "--fix", f"expected NAME=VALUE with a number, got {it!r}",
                                       what="option") from None
    return out


def _parse_bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    out: dict[str, list[float]] = {}
    for it in items:
        name, sep, rng = it.partition("=")
        lo, sep2, hi = rng.partition(":")
        try:
            if not (sep and sep2):
                raise ValueError
            out[name.strip()] = [float(lo), float(hi)]
        except ValueError:
            raise CalibrationDataError("<command line>", "--bound", f"expected NAME=LO:HI with two numbers, got {it!r}",
                                       what="option") from None
    return validate_bounds(out, "<command line>", field_prefix="--bound")


def _command_line() -> str:
    """'thermalsim calibrate <the options given>' reconstructed from sys.argv (for the report)."""
    argv = list(sys.argv[1:])
    if "calibrate" in argv:
        argv = argv[argv.index("calibrate") + 1:]
    return " ".join(["thermalsim", "calibrate"] + [shlex.quote(a) for a in argv])


def run(args: argparse.Namespace) -> int:
    """Run ``thermalsim calibrate``; returns the exit code (0 ok, 2 unusable data or options, 4 output not
    writable; docs/exit-codes.md)."""
    try:
        mapping = build_mapping(args)
        fixed: dict[str, float] | None = _parse_fixed(args.fix) if args.fix else None
        if args.no_anchor:
            fixed = fixed or {}
        opts = CalibrationOptions(
            p=args.p, n_folds=args.folds, exhaustive=args.exhaustive, seed=args.seed, n_boot=args.bootstrap,
            plant_tau_s=args.plant_tau_s, fixed=fixed, two_region=not args.no_two_region, sensor=args.sensor,
            compare_solar=not args.no_compare_solar, room_id=args.room_id, building_name=args.building_name,
            progress=not args.no_progress, command=_command_line(), bounds=_parse_bounds(args.bound) or None,
        )
        out = run_calibration(mapping, Path(args.out), opts)
    except CalibrationDataError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except ValueError as exc:   # bad option combinations (e.g. unknown --fix name, plant tick)
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except OutputError as exc:  # the output folder is not writable, disk full: names the path
        print(f"error: {exc}", file=sys.stderr)
        return ExitCode.OUTPUT_ERROR
    cv, f = out.cv, out.fit
    d = out.data
    how = "detected from the timestamps" if d.step_detected else "declared"
    resampled = f", calibrated at {d.step_s:g} s" if d.step_s != d.file_step_s else ""
    print(f"data        {d.source}: {d.n_days} days used, {len(d.dropped)} dropped; sampled every "
          f"{d.file_step_s:g} s ({how}){resampled}")
    print(f"leave-{cv.p}-out  RMSE {cv.mean_rmse_c:.3f} K (sigma {cv.sd_rmse_c:.3f} K) over {len(cv.folds)} of "
          f"{cv.n_combinations} folds; per day {cv.day_mean_rmse_c:.3f} K (sigma {cv.day_sd_rmse_c:.3f} K)")
    print(f"baseline    persistence {cv.persistence_mean_rmse_c:.3f} K; paper 1.52 K (sigma 0.18 K)")
    for a in out.alternatives:
        print(f"  {a.label}: RMSE {a.cv.mean_rmse_c:.3f} K (sigma {a.cv.sd_rmse_c:.3f} K)")
    for e in f.estimates:
        unc = "" if e.fixed else f" ± {e.se:.3g} (SE)" + (f", bootstrap [{e.boot_low:.4g}, {e.boot_high:.4g}]"
                                                         if e.boot_low == e.boot_low else "")
        print(f"  {e.name:18s} {e.value:12.5g} {e.unit:5s}{unc}  [{e.status}]")
    print(f"  (training fit: free-run RMSE {f.rmse_c:.3f} K; one-step-ahead ({step_label(d.step_s)}) RMSE "
          f"{f.one_step_rmse_c:.3f} K, shown only as a contrast)")
    for note in at_bound_notes(f):
        print(f"WARNING: {note}", file=sys.stderr)
    if out.two_region is not None:
        st = {n: out.two_region.estimate(n).status for n in ("c_oc_kj_k", "alpha_in_kw_k")}
        print(f"two-region  {', '.join(f'{k}: {v}' for k, v in st.items())}")
    for k, v in out.files.items():
        print(f"wrote       {v}  ({k})")
    return 0
