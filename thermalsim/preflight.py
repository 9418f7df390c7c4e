"""Checks run before anything starts: what ``thermalsim validate`` reports and ``thermalsim run``
(both modes) does first, so that every bad input is refused before a process is spawned or a
file is written (docs/exit-codes.md).

In order: the output folder is writable (OutputError -> exit 4); the weather file covers the
run and the last forecast's horizon (WeatherGapError -> exit 2); the occupancy source loads,
the pool is built and every (day, room) has its erroneous prediction (OccupancyDataError /
NoCandidateError -> exit 2, with the candidate table); the controller accepts its options
(unknown options are already refused when the scenario is loaded).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Callable

from thermalsim.outputs import OutputError, ensure_dir
from thermalsim.scenario import Scenario

__all__ = ["check_output_folder", "preflight"]

Emit = Callable[[str], None]


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_folder(out_dir: str | os.PathLike, *, create: bool) -> Path:
    """Make sure results can be written to ``out_dir`` (OutputError naming the path if not).

    ``create=False`` (validate) writes nothing when the folder does not exist yet: its
    nearest existing ancestor must be a writable folder. ``create=True`` (run) creates the
    folder. An existing folder is probed by creating and removing a temporary file, which
    also catches read-only file systems and, unlike permission bits, works as root.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(out, "exists and is not a folder")
    if not out.exists():
        if create:
            ensure_dir(out)
        else:
            anc = _nearest_existing(out)
            if not anc.is_dir():
                raise OutputError(out, f"{anc} is not a folder")
            if not os.access(anc, os.W_OK | os.X_OK):
                raise OutputError(out, f"cannot create it: {anc} is not writable")
            return out
    try:
        fd, probe = tempfile.mkstemp(prefix=".thermalsim-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(out, f"folder is not writable ({exc.strerror or exc})") from None
    return out


def preflight(sc: Scenario, out_dir: str | os.PathLike, *, create_output: bool,
              emit: Emit = lambda line: None) -> None:
    """Run every check of the module docstring; raises the first failure, ``emit`` reports progress."""
    from thermalsim.cache import cache_dir
    from thermalsim.occupancy.setup import candidate_report, scenario_assignment, scenario_pool
    from thermalsim.runtime.plan import make_core

    existed = Path(out_dir).is_dir()
    out = check_output_folder(out_dir, create=create_output)
    emit(f"output      {out} ({'writable' if existed or create_output else 'does not exist yet; can be created'})")
    weather: Any = make_core("weather", sc, sc.run_id)
    first, last = weather.weather.first_time, weather.weather.last_time
    horizon_h = sc.horizon_steps * sc.decision_period_ticks * 30 / 3600
    emit(f"weather     {sc.weather_source}: covers the run and a {horizon_h:g}-h forecast horizon "
         f"(file {str(first)[:16].replace('T', ' ')} .. {str(last)[:16].replace('T', ' ')})")
    pool = scenario_pool(sc, cache_dir=cache_dir())
    report = candidate_report(sc, pool)
    for line in report.format().splitlines():
        emit(line)
    assignment = scenario_assignment(sc, pool)
    if sc.occupancy_error_pct > 0:
        achieved = [p.achieved_error_pct for p in assignment.picks]
        emit(f"injection   {sc.occupancy_error_pct:g} % pattern {sc.occupancy_pattern}: every (day, room) has its "
             f"prediction; achieved {min(achieved):.2f} .. {max(achieved):.2f} %")
    make_core("controller", sc, sc.run_id)
    emit(f"controller  {sc.controller}: options {sorted(sc.controller_options) or 'none'} accepted")
    if sc.bms_point_map is not None:
        check_building(sc, emit)


def check_building(sc: Scenario, emit: Emit = lambda line: None) -> None:
    """The point map against the building's device, before anything is written: the device
    answers (DeviceUnreachable, within ``(apdu_retries + 1) * apdu_timeout_s``), every mapped
    object exists with the map's unit, every command point is commandable (ConfigError)."""
    from thermalsim.services.bms.core import load_scenario_point_map, open_checked_link

    if sc.bms_virtual_building and not os.environ.get("THERMALSIM_BMS_ADDRESS"):
        emit("building    virtual: `thermalsim run` starts it on a free port (its point map is checked then)")
        return
    pm = load_scenario_point_map(sc)
    with open_checked_link(pm):
        pass
    emit(f"building    {pm.device.address}: {len(pm.reads)} readings and {len(pm.writes)} command points of "
         f"{pm.path} agree with the device (priority {pm.device.priority})")
