"""From a scenario's ``[occupancy]`` table to the pool, the assignment and the candidate report.

One place decides, for every run mode and for ``thermalsim validate``:

* which real strings a source gives (:func:`source_days`: the bundled UCI + Arup weekdays,
  or a user's CSV read with the scenario's time zone, gap rule and hold time, filtered by
  weekdays and holidays, each left-out day with its reason);
* the error-injection pool (:func:`scenario_pool`): those real strings, plus - with
  ``pool = "real+generated"`` (default) - ``pool_generated`` strings from a Page et al.
  (2008) model fitted on the same real strings, labelled generated with the calibration
  source and seed;
* which real strings may be actual occupancy (``actuals``) and the assignment of strings to
  rooms and days with the erroneous predictions (:func:`scenario_assignment`);
* how many days have enough candidates at each error level, and why not
  (:func:`candidate_report`), including the granularity of the source: strings read from
  data sampled every ``P`` seconds change state only every ``P``, so distances between them
  move in steps of ``P / 86400`` (hourly: 4.17 %), and some error windows cannot contain a
  real string at all.

Paper §4.2 (Jain et al., Energy Informatics 1:60, 2018); docs/occupancy.md §6.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from thermalsim.cache import ProcessMemo
from thermalsim.occupancy.datasets import data_path, load_generic_csv
from thermalsim.occupancy.injection import (
    PAPER_ERROR_LEVELS_PCT,
    NoCandidateError,
    candidates,
)
from thermalsim.occupancy.injector import Assignment, build_assignment, eligible_actuals
from thermalsim.occupancy.pool import OccupancyPool, bundled_sources, grow_pool, select_days
from thermalsim.occupancy.strings import SAMPLES_PER_DAY, TICK_S, OccupancyDay, change_quantum_slots
from thermalsim.timeparse import format_period, parse_timezone

if TYPE_CHECKING:  # pragma: no cover
    from importlib.resources.abc import Traversable

    from thermalsim.scenario import Scenario

__all__ = [
    "SourceDays",
    "ScenarioPool",
    "LevelAvailability",
    "CandidateReport",
    "source_days",
    "scenario_pool",
    "needed_candidates",
    "scenario_actual_indices",
    "scenario_assignment",
    "candidate_report",
    "report_levels",
]

#: a real source whose strings change state more often than this per day looks like a raw
#: motion signal (the Arup PIR desk: 124 transitions/day; the UCI ground truth: 12)
_PIR_HINT_TRANSITIONS = 20.0


@dataclass(frozen=True)
class SourceDays:
    """The real strings of a scenario's occupancy source.

    sources  : per source name, the kept strings (one generator is fitted per source)
    excluded : every day left out, with the reason (weekend, holiday, gaps, empty)
    label    : "bundled" or the CSV path
    hold_time_s : hold applied when reading [s]
    """

    sources: tuple[tuple[str, tuple[OccupancyDay, ...]], ...]
    excluded: tuple[tuple[OccupancyDay, str], ...]
    label: str
    hold_time_s: float

    @property
    def real(self) -> tuple[OccupancyDay, ...]:
        return tuple(d for _, days in self.sources for d in days)


def source_days(sc: Scenario) -> SourceDays:
    """Read the scenario's occupancy source (bundled data or a CSV) into real strings.

    Raises OccupancyDataError (file:line: reason) for a malformed file and ValueError if
    no usable day is left (the message lists why days were left out).
    """
    hold_s = float(sc.occupancy_hold_time_min) * 60.0
    if sc.occupancy_source == "bundled":
        srcs = bundled_sources(hold_s)
        return SourceDays(tuple((n, tuple(d)) for n, d in srcs), (), "bundled", hold_s)
    zone = parse_timezone(sc.occupancy_timezone) if sc.occupancy_timezone else None
    days = load_generic_csv(sc.occupancy_source, max_gap_s=sc.occupancy_max_gap_s, partial_days=True,
                            timezone=zone, hold_time_s=hold_s)
    sel = select_days(days, weekdays_only=sc.occupancy_weekdays_only, holidays=sc.occupancy_holidays,
                      min_occupied_fraction=1e-9)
    if not sel.kept:
        summary = _reason_summary(sel.excluded) or "the file has no readings"
        raise ValueError(f"{sc.occupancy_source}: no usable day with occupancy (days left out: {summary}); "
                         "a pool needs whole days (gaps are never filled; see occupancy.max_gap_s)")
    name = Path(sc.occupancy_source).stem
    return SourceDays(((name, sel.kept),), sel.excluded, sc.occupancy_source, hold_s)


@dataclass(frozen=True, eq=False)
class ScenarioPool:
    """A scenario's error-injection pool and what it is made of.

    pool           : strings and error matrix (real first, then generated)
    source         : the SourceDays it was built from
    actual_indices : pool indices of the real strings with occupancy (candidates for actuals)
    """

    pool: OccupancyPool
    source: SourceDays
    actual_indices: np.ndarray

    @property
    def n_real(self) -> int:
        return int((~self.pool.generated).sum())

    @property
    def n_generated(self) -> int:
        return int(self.pool.generated.sum())

    @property
    def real_sampling_periods_s(self) -> tuple[float, ...]:
        return tuple(sorted({d.sampling_period_s for d in self.pool.days if not d.generated}))

    @property
    def real_change_quantum_slots(self) -> int:
        """State changes of every real string fall on multiples of this many 30-s slots."""
        real = self.pool.bits[~self.pool.generated]
        return change_quantum_slots(real) if len(real) else 1

    def describe(self) -> str:
        """One paragraph: what the pool holds, with provenance."""
        src = self.source
        periods = ", ".join(format_period(p) for p in self.real_sampling_periods_s)
        spaces = sorted({d.space_id for d in src.real})
        hold = f"hold {src.hold_time_s / 60:g} min" if src.hold_time_s else "no hold"
        out = (f"{self.n_real} real string(s) from {src.label} ({len(spaces)} space(s), sampled every {periods}, "
               f"{hold}")
        if src.excluded:
            out += f"; {len(src.excluded)} day(s) left out: {_reason_summary(src.excluded)}"
        out += ")"
        if self.n_generated:
            counts: dict[str, int] = {}
            for d in self.pool.days:
                if d.generated:
                    counts[d.source] = counts.get(d.source, 0) + 1
            out += f" + {self.n_generated} generated (" + "; ".join(f"{n} {label}" for label, n in counts.items()) + ")"
        return out


def _reason_summary(excluded: tuple[tuple[OccupancyDay, str], ...]) -> str:
    reasons: dict[str, int] = {}
    for _, why in excluded:
        if why.startswith("occupied fraction"):
            key = "empty (nobody there)"
        elif why.startswith("observed fraction"):
            key = "with gaps"
        else:
            key = why.split(" (")[0]   # weekend, holiday
        reasons[key] = reasons.get(key, 0) + 1
    return ", ".join(f"{n} {r}" for r, n in sorted(reasons.items()))


def scenario_pool(sc: Scenario, *, cache_dir: str | os.PathLike | None = None,
                  memo: PoolMemo | None = None) -> ScenarioPool:
    """The pool a scenario draws from (docs/occupancy.md §6); deterministic in the scenario.

    ``memo``: reuse a pool this process built before from the same inputs (:class:`PoolMemo`).
    """
    if memo is not None:
        return memo.get(sc, lambda: scenario_pool(sc, cache_dir=cache_dir),
                        extra=(None if cache_dir is None else str(cache_dir),))
    src = source_days(sc)
    n_gen = sc.occupancy_pool_generated if sc.occupancy_pool == "real+generated" else 0
    note = f"hold {src.hold_time_s:g} s" if src.hold_time_s else ""
    pool = grow_pool(src.sources, n_gen, seed=sc.occupancy_pool_seed, profile_mode=sc.occupancy_generator,
                     calibration_note=note, cache_dir=cache_dir)
    actual = np.array([i for i, d in enumerate(pool.days) if not d.generated and d.occupied_fraction > 0],
                      dtype=np.int64)
    actual.setflags(write=False)       # immutable like the pool's arrays, so a reused pool is unchanged
    return ScenarioPool(pool, src, actual)


#: the ``occupancy_*`` fields of a scenario that only the assignment reads (which strings are
#: actual and which predictions are drawn), not the pool: runs differing only in these share it
ASSIGNMENT_ONLY_FIELDS = frozenset({"occupancy_error_pct", "occupancy_pattern", "occupancy_tolerance_pct",
                                    "occupancy_replace", "occupancy_actuals"})


def _source_digest(sc: Scenario) -> str:
    """sha256 of the bytes the pool is read from: every bundled occupancy file, or the CSV."""
    h = hashlib.sha256()
    if sc.occupancy_source == "bundled":
        stack = [data_path()]
        files: list[Traversable] = []
        while stack:
            node = stack.pop()
            for child in node.iterdir():
                (stack if child.is_dir() else files).append(child)
        for f in sorted(files, key=lambda n: str(n)):
            h.update(f"{f}\0".encode())
            h.update(f.read_bytes())
    else:
        h.update(Path(sc.occupancy_source).read_bytes())
    return h.hexdigest()


def pool_key(sc: Scenario) -> tuple[object, ...]:
    """What a scenario's pool is built from: every ``occupancy_*`` field of the scenario except
    the assignment's (:data:`ASSIGNMENT_ONLY_FIELDS`; a field added later is part of the key
    unless named there), and the digest of the source files' bytes."""
    fields = tuple((f.name, getattr(sc, f.name)) for f in dataclasses.fields(sc)
                   if f.name.startswith("occupancy_") and f.name not in ASSIGNMENT_ONLY_FIELDS)
    return fields + (("source_sha256", _source_digest(sc)),)


class PoolMemo(ProcessMemo["ScenarioPool"]):
    """Pools built by this process, reused by later runs with the same :func:`pool_key`.

    A campaign worker runs many scenarios that differ only in error level, pattern, strategy
    or date; their pool (the bundled strings, the generated ones, the error matrix) is the
    same, and building it is most of a non-MPC run's start-up. The key holds the source files'
    digest, so a changed file is a new pool. A pool is immutable (frozen dataclasses,
    read-only arrays), so reusing one cannot change a result; at most ``max_entries`` are
    kept (least recently used dropped).
    """

    def __init__(self, max_entries: int = 4):
        super().__init__(max_entries)

    def get(self, sc: Scenario, build: Callable[[], ScenarioPool], extra: tuple[object, ...] = ()) -> ScenarioPool:
        """The pool of ``pool_key(sc) + extra`` (``extra``: e.g. the error-matrix cache folder
        the build writes to), built with ``build`` if this process has none."""
        return self.get_or_build(pool_key(sc) + extra, build)


#: the memo the occupancy service uses: one per process (a campaign worker, a service process)
PROCESS_POOL_MEMO = PoolMemo()


def needed_candidates(sc: Scenario) -> int:
    """Candidates a (day, room) needs: the paper's 15 distinct patterns, or 1 with replace = true."""
    from thermalsim.scenario import N_PATTERNS

    return 1 if sc.occupancy_replace else N_PATTERNS


def report_levels(sc: Scenario) -> tuple[float, ...]:
    """The paper's error levels 5-20 % plus the scenario's own level."""
    levels = {e for e in PAPER_ERROR_LEVELS_PCT if e > 0}
    if sc.occupancy_error_pct > 0:
        levels.add(float(sc.occupancy_error_pct))
    return tuple(sorted(levels))


def scenario_actual_indices(sc: Scenario, sp: ScenarioPool) -> np.ndarray:
    """Pool indices the actual occupancy is drawn from (``occupancy.actuals``)."""
    if sc.occupancy_actuals != "eligible":
        return sp.actual_indices
    paper = tuple(e for e in PAPER_ERROR_LEVELS_PCT if e > 0)
    need = needed_candidates(sc)
    idx = eligible_actuals(sp.pool, error_levels_pct=paper, n_patterns=need,
                           tolerance_pct=sc.occupancy_tolerance_pct, indices=sp.actual_indices)
    if idx.size == 0:
        raise NoCandidateError(
            0, need, float(paper[0]), sc.occupancy_tolerance_pct,
            f"every level {', '.join(f'{e:g}' for e in paper)} % (occupancy.actuals = \"eligible\": no real "
            f"string of {sp.source.label} has {need} candidates at all of them; `thermalsim validate` shows the "
            "counts per level)")
    return idx


def scenario_assignment(sc: Scenario, sp: ScenarioPool) -> Assignment:
    """Actual and predicted occupancy of every room and day (raises NoCandidateError naming the day)."""
    from thermalsim.scenario import N_PATTERNS

    return build_assignment(
        sp.pool, list(sc.rooms), sc.days + sc.warmup_days, sc.occupancy_error_pct, sc.occupancy_pattern,
        sc.seed, tolerance_pct=sc.occupancy_tolerance_pct, n_patterns=N_PATTERNS,
        actual_indices=scenario_actual_indices(sc, sp), replace=sc.occupancy_replace,
    )


# ------------------------------------------------------------------ candidate report


@dataclass(frozen=True)
class LevelAvailability:
    """Candidates at one error level for every possible actual string.

    real_counts, generated_counts : per actual string, candidates that are real / generated
    reachable_by_real : False if the source's granularity makes a real candidate impossible
    short : (label, count) of the actual strings with fewer than ``needed`` candidates
    """

    error_pct: float
    needed: int
    real_counts: np.ndarray
    generated_counts: np.ndarray
    reachable_by_real: bool
    short: tuple[tuple[str, int], ...]

    @property
    def n_days(self) -> int:
        return int(self.real_counts.size)

    @property
    def n_ok(self) -> int:
        return self.n_days - len(self.short)


@dataclass(frozen=True)
class CandidateReport:
    """Per error level, how many real days have enough candidates, and why not."""

    pool_description: str
    tolerance_pct: float
    needed: int
    levels: tuple[LevelAvailability, ...]
    quantum_slots: int
    hints: tuple[str, ...]

    @property
    def step_pct(self) -> float:
        """Step of the distance between two real strings [percentage points]."""
        return 100.0 * self.quantum_slots / SAMPLES_PER_DAY

    def level(self, error_pct: float) -> LevelAvailability:
        for lv in self.levels:
            if math.isclose(lv.error_pct, error_pct):
                return lv
        raise KeyError(error_pct)

    def format(self) -> str:
        """The report as text (what ``thermalsim validate`` prints)."""
        need = f"{self.needed} distinct pattern(s)" if self.needed > 1 else "1 candidate (occupancy.replace = true)"
        lines = [f"occupancy pool: {self.pool_description}",
                 f"candidates per (day, room): within +/- {self.tolerance_pct:g} pp of the level, {need} needed"]
        if self.quantum_slots > 1:
            lines.append(
                f"granularity: every real string changes state only on a {format_period(self.quantum_slots * TICK_S)} "
                f"grid, so distances between real strings move in steps of {self.step_pct:.2f} %")
        lines.append(f"{'level':>7}  {'days with enough':>16}  {'median real / generated candidates':>34}  why not")
        for lv in self.levels:
            med_r = int(np.median(lv.real_counts)) if lv.n_days else 0
            med_g = int(np.median(lv.generated_counts)) if lv.n_days else 0
            why = _why_not(lv, self)
            lines.append(f"{lv.error_pct:>6g}%  {f'{lv.n_ok} of {lv.n_days}':>16}  {f'{med_r} / {med_g}':>34}  {why}")
        lines += [f"hint: {h}" for h in self.hints]
        return "\n".join(lines)


def _reachable(error_pct: float, step_pct: float, tol_pct: float) -> bool:
    """Is some multiple m >= 1 of the step within the window error_pct +/- tol_pct?"""
    if step_pct <= 0:
        return True
    m = max(1, round(error_pct / step_pct))
    return any(abs(k * step_pct - error_pct) <= tol_pct + 1e-9 for k in (m - 1, m, m + 1) if k >= 1)


def _why_not(lv: LevelAvailability, rep: CandidateReport) -> str:
    parts = []
    if not lv.reachable_by_real:
        nearest = sorted({k * rep.step_pct for k in range(1, 200)}, key=lambda v: abs(v - lv.error_pct))[:2]
        parts.append(f"no real string can be {lv.error_pct:g} +/- {rep.tolerance_pct:g} % away (nearest steps "
                     + ", ".join(f"{v:.2f}" for v in sorted(nearest)) + " %)"
                     + ("; only generated strings qualify" if lv.generated_counts.any() else ""))
    if lv.short:
        shown = ", ".join(f"{label} ({n})" for label, n in lv.short[:4])
        more = f" and {len(lv.short) - 4} more" if len(lv.short) > 4 else ""
        parts.append(f"{len(lv.short)} day(s) with fewer than {lv.needed}: {shown}{more}")
    return "; ".join(parts) if parts else "-"


def candidate_report(sc: Scenario, sp: ScenarioPool, levels: tuple[float, ...] | None = None) -> CandidateReport:
    """How many of the pool's real days have enough candidates at each level (see module docstring)."""
    levels = report_levels(sc) if levels is None else levels
    tol = sc.occupancy_tolerance_pct
    need = needed_candidates(sc)
    gen = sp.pool.generated
    q = sp.real_change_quantum_slots
    step = 100.0 * q / SAMPLES_PER_DAY
    out = []
    for e in levels:
        real_c = np.zeros(sp.actual_indices.size, dtype=np.int64)
        gen_c = np.zeros(sp.actual_indices.size, dtype=np.int64)
        short = []
        for r, i in enumerate(sp.actual_indices):
            cand = candidates(sp.pool.distances[i], e, tol, exclude=(int(i),))
            g = int(gen[cand].sum())
            real_c[r], gen_c[r] = cand.size - g, g
            if cand.size < need:
                d = sp.pool.days[i]
                short.append((f"{d.space_id} {d.date.isoformat()}", int(cand.size)))
        out.append(LevelAvailability(float(e), need, real_c, gen_c, _reachable(e, step, tol) if q > 1 else True,
                                     tuple(short)))
    hints = []
    real_bits = sp.pool.bits[sp.actual_indices] if sp.actual_indices.size else np.zeros((0, SAMPLES_PER_DAY))
    if len(real_bits):
        transitions = float(np.abs(np.diff(real_bits.astype(np.int8), axis=1)).sum(axis=1).mean())
        if transitions > _PIR_HINT_TRANSITIONS and sp.source.hold_time_s == 0:
            hints.append(f"the real strings change state {transitions:.0f} times a day on average, typical of a raw "
                         "motion (PIR) signal; consider occupancy.hold_time_min = 20 (docs/occupancy.md)")
    own = [lv for lv in out if sc.occupancy_error_pct > 0 and math.isclose(lv.error_pct, sc.occupancy_error_pct)]
    if own and own[0].short:   # remedies only when the scenario's own level is short of candidates
        if sp.n_generated == 0:
            hints.append('add generated strings fitted on the source: occupancy.pool = "real+generated" '
                         "(occupancy.pool_generated sets how many)")
        hints.append("other remedies: widen occupancy.tolerance_pct, set occupancy.replace = true (repeated picks), "
                     'or occupancy.actuals = "eligible" (only real strings with enough candidates at every level)')
    return CandidateReport(sp.describe(), tol, need, tuple(out), q, tuple(hints))
