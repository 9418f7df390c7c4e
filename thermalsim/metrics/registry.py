"""The run KPIs, declared once: key, unit, what it is, the equation it implements, and how it
is computed from the accumulated sufficient statistics (BOPTEST's core_kpi specification is
the model: a KPI is specified before it is computed, with a stable short key and a unit).

A KPI is a :class:`KpiSpec` in :data:`RUN_KPIS`. Its ``value`` reads a :class:`WindowStats`
(sums over the evaluated ticks: docs/kpis.md §6) and returns a float. Adding a KPI therefore
touches this file (its spec, and a new sum in :class:`WindowStats` if it needs one) and
docs/kpis.md (its specification). Units are taken from here, never guessed from key names.

Key templates: ``{room}`` expands to every room id (building order), ``{tol}`` to every
discomfort tolerance suffix ("" for 0 K, "_tol001" for 0.01 K); ``per_day`` KPIs are also
reported as ``day<d>_<key>`` when the window spans more than one day.

[1] Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60 (2018), §4.4, Eqs. 10-14.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import numpy as np

__all__ = ["WindowStats", "KpiSpec", "RUN_KPIS", "ISO_REASONS", "expand_keys", "kpi_unit", "kpi_spec",
           "kpi_table_markdown"]

#: reasons the ISO PMV can be NaN (thermalsim.metrics.iso), in report order
ISO_REASONS: tuple[str, ...] = ("t_db", "t_r", "v_r", "pmv", "other")


@dataclass
class WindowStats:
    """Sufficient statistics of a window of ticks (one day, or all evaluated days).

    Sums of per-tick power [kW * ticks], per-room counts of occupied and missed samples, sums
    of the miss in kelvin [K * ticks] and of the room-limit excursion [K * ticks], maxima [K],
    and the ISO 7730 counts. Integer counts are exact; float sums are taken over aligned
    chunks of ticks in a fixed order, so any slicing of a run gives the same bits.
    """

    n_rooms: int
    n_tol: int
    n_ticks: int = 0
    power: float = 0.0
    heating: float = 0.0
    cooling: float = 0.0
    fan: float = 0.0
    spot: float = 0.0
    occ: np.ndarray = field(init=False)           # (n_rooms,) occupied samples
    miss: np.ndarray = field(init=False)          # (n_tol, n_rooms) occupied samples outside the band
    miss_k_ticks: np.ndarray = field(init=False)  # (n_rooms,) sum of the miss D/P1 [K * ticks]
    max_miss_k: float = float("nan")
    lim_k_ticks: np.ndarray = field(init=False)   # (n_rooms,) sum of the room-limit excursion [K * ticks]
    lim_max_k: float = 0.0
    iso_valid: np.ndarray = field(init=False)     # (n_rooms,) occupied samples with an ISO PMV
    iso_miss: np.ndarray = field(init=False)      # (n_rooms,) ... of them outside the ISO bounds
    iso_catb: np.ndarray = field(init=False)      # (n_rooms,) ... of them with |PMV| > 0.5
    iso_nan: np.ndarray = field(init=False)       # (n_rooms,) occupied samples without an ISO PMV
    iso_reason: np.ndarray = field(init=False)    # (len(ISO_REASONS),) occupied samples per failed limit
    guard_commands: int = 0                       # commands a wall-clock safety net decided (whole run)

    def __post_init__(self) -> None:
        nr = self.n_rooms
        self.occ = np.zeros(nr, dtype=np.int64)
        self.miss = np.zeros((self.n_tol, nr), dtype=np.int64)
        self.miss_k_ticks = np.zeros(nr, dtype=float)
        self.lim_k_ticks = np.zeros(nr, dtype=float)
        self.iso_valid = np.zeros(nr, dtype=np.int64)
        self.iso_miss = np.zeros(nr, dtype=np.int64)
        self.iso_catb = np.zeros(nr, dtype=np.int64)
        self.iso_nan = np.zeros(nr, dtype=np.int64)
        self.iso_reason = np.zeros(len(ISO_REASONS), dtype=np.int64)

    def add(self, other: "WindowStats") -> None:
        self.n_ticks += other.n_ticks
        self.power += other.power
        self.heating += other.heating
        self.cooling += other.cooling
        self.fan += other.fan
        self.spot += other.spot
        self.occ += other.occ
        self.miss += other.miss
        self.miss_k_ticks += other.miss_k_ticks
        seen = [v for v in (self.max_miss_k, other.max_miss_k) if not math.isnan(v)]
        self.max_miss_k = max(seen) if seen else float("nan")
        self.lim_k_ticks += other.lim_k_ticks
        self.lim_max_k = max(self.lim_max_k, other.lim_max_k)
        self.iso_valid += other.iso_valid
        self.iso_miss += other.iso_miss
        self.iso_catb += other.iso_catb
        self.iso_nan += other.iso_nan
        self.iso_reason += other.iso_reason
        self.guard_commands += other.guard_commands


@dataclass(frozen=True)
class Ctx:
    """What a KPI's value function may use besides the sums: tick length [h], the room and
    tolerance of the key being computed."""

    tick_h: float
    room: int = -1
    tol: int = -1


def _pct(num: float, den: float) -> float:
    return 100.0 * float(num) / float(den) if den else float("nan")


@dataclass(frozen=True)
class KpiSpec:
    """One KPI: stable key template, unit, description, the equation it implements, value."""

    key: str
    unit: str
    description: str
    equation: str
    value: Callable[[WindowStats, Ctx], float]
    nan_note: Callable[[WindowStats, Ctx], str] = lambda s, c: "no occupied sample"
    per_day: bool = False
    needs_iso: bool = False

    @property
    def per_room(self) -> bool:
        return "{room}" in self.key

    @property
    def per_tol(self) -> bool:
        return "{tol}" in self.key


def _iso_note(s: WindowStats, c: Ctx) -> str:
    occupied = s.occ[c.room] if c.room >= 0 else s.occ.sum()
    return "no occupied sample" if not occupied else "every occupied sample is outside the ISO 7730 limits"


RUN_KPIS: tuple[KpiSpec, ...] = (
    KpiSpec("ener_tot_kwh", "kWh", "energy: AHU heating + cooling + supply fan + SPOT heaters", "Eq. 10 [1]",
            lambda s, c: s.power * c.tick_h, per_day=True),
    KpiSpec("ener_heat_kwh", "kWh", "energy of the AHU heating coil", "Eq. 10 [1]", lambda s, c: s.heating * c.tick_h),
    KpiSpec("ener_cool_kwh", "kWh", "energy of the AHU cooling coil", "Eq. 10 [1]", lambda s, c: s.cooling * c.tick_h),
    KpiSpec("ener_fan_kwh", "kWh", "energy of the AHU supply fan", "Eq. 10 [1]", lambda s, c: s.fan * c.tick_h),
    KpiSpec("ener_spot_kwh", "kWh", "energy of the SPOT heaters", "Eq. 10 [1]", lambda s, c: s.spot * c.tick_h),
    KpiSpec("n_days", "day", "evaluated days (warm-up excluded)", "-", lambda s, c: s.n_ticks * c.tick_h / 24.0),
    KpiSpec("ener_per_day_kwh", "kWh/day", "energy per evaluated day", "Eq. 10 [1] / n_days",
            lambda s, c: s.power * c.tick_h / (s.n_ticks * c.tick_h / 24.0) if s.n_ticks else float("nan"),
            nan_note=lambda s, c: "empty window"),
    KpiSpec("disc_pct_pooled{tol}", "%", "occupied room-samples with PMV outside the bounds, all rooms pooled",
            "Eq. 13 [1] (occupied samples only)", lambda s, c: _pct(s.miss[c.tol].sum(), s.occ.sum()), per_day=True),
    KpiSpec("disc_pct_{room}{tol}", "%", "occupied samples of one room with PMV outside the bounds",
            "Eq. 13 [1] (occupied samples only)", lambda s, c: _pct(s.miss[c.tol, c.room], s.occ[c.room])),
    KpiSpec("occ_samples_pooled", "samples", "occupied room-samples (the denominator of Eq. 13)", "-",
            lambda s, c: float(s.occ.sum())),
    KpiSpec("occ_samples_{room}", "samples", "occupied samples of one room", "-", lambda s, c: float(s.occ[c.room])),
    KpiSpec("tdis_kh", "K h/room", "degree-hours of discomfort, mean over rooms", "BOPTEST tdis; D of Eq. 12 [1] / P1",
            lambda s, c: float((s.miss_k_ticks * c.tick_h).mean()) if s.n_rooms else float("nan"), per_day=True),
    KpiSpec("tdis_{room}_kh", "K h", "degree-hours of discomfort of one room", "BOPTEST tdis; D of Eq. 12 [1] / P1",
            lambda s, c: float(s.miss_k_ticks[c.room] * c.tick_h)),
    KpiSpec("disc_max_k", "K", "largest miss over occupied samples, D/P1", "Eq. 12 [1] / P1",
            lambda s, c: s.max_miss_k),
    KpiSpec("lim_viol_kh", "K h/room", "degree-hours outside the room limits (any region, occupied or not), "
            "mean over rooms", "room limits of the building (18..28 degC)",
            lambda s, c: float((s.lim_k_ticks * c.tick_h).mean()) if s.n_rooms else float("nan")),
    KpiSpec("lim_viol_max_k", "K", "largest excursion outside the room limits", "room limits of the building",
            lambda s, c: float(s.lim_max_k)),
    KpiSpec("ctrl_wallclock_guard_n", "commands", "controller commands whose values a wall-clock safety net "
            "decided (warm-up included); a run with any is not reproducible", "- (status 'wallclock-guard')",
            lambda s, c: float(s.guard_commands)),
    KpiSpec("disc_pct_iso_pooled", "%", "Eq. 13 with ISO 7730 PMV and the band's ISO bounds, pooled",
            "Eq. 13 [1], ISO 7730 PMV", lambda s, c: _pct(s.iso_miss.sum(), s.iso_valid.sum()), nan_note=_iso_note,
            needs_iso=True),
    KpiSpec("disc_pct_iso_catb_pooled", "%", "occupied valid samples with |ISO PMV| > 0.5 (category B)",
            "ISO 7730 category B", lambda s, c: _pct(s.iso_catb.sum(), s.iso_valid.sum()), nan_note=_iso_note,
            needs_iso=True),
    KpiSpec("disc_pct_iso_{room}", "%", "Eq. 13 with ISO 7730 PMV, one room", "Eq. 13 [1], ISO 7730 PMV",
            lambda s, c: _pct(s.iso_miss[c.room], s.iso_valid[c.room]), nan_note=_iso_note, needs_iso=True),
    KpiSpec("iso_nan_occ_samples", "samples", "occupied samples without an ISO PMV (outside ISO 7730 limits)",
            "ISO 7730 applicability", lambda s, c: float(s.iso_nan.sum()), needs_iso=True),
)

_FIELD = {"room": r"[A-Za-z0-9_-]+", "tol": r"(?:_tol\d{3})?"}


def _template_pattern(spec: KpiSpec) -> re.Pattern[str]:
    """Exact matcher of a declared key template (placeholders only; never a guess from names)."""
    parts = re.split(r"(\{room\}|\{tol\})", spec.key)
    body = "".join(_FIELD[p[1:-1]] if p in ("{room}", "{tol}") else re.escape(p) for p in parts)
    day = r"(?:day\d+_)?" if spec.per_day else ""
    return re.compile(f"^{day}{body}$")


#: the matchers of the declared templates, built from RUN_KPIS as it is when first asked for
#: (so everything follows the one table: adding a KPI is its row there)
_PATTERNS_OF: dict[int, tuple[tuple[KpiSpec, ...], list[tuple[re.Pattern[str], KpiSpec]]]] = {}


def _patterns() -> list[tuple[re.Pattern[str], KpiSpec]]:
    """The template matchers of :data:`RUN_KPIS`, literal templates first, so "disc_pct_pooled"
    is not taken for a room called "pooled"."""
    specs = RUN_KPIS
    built = _PATTERNS_OF.get(id(specs))
    if built is None or built[0] is not specs:
        built = _PATTERNS_OF[id(specs)] = (specs, sorted(((_template_pattern(s), s) for s in specs),
                                                         key=lambda ps: (ps[1].per_room, ps[1].per_tol)))
    return built[1]


def kpi_spec(key: str) -> KpiSpec:
    """The declared spec a key was expanded from (KeyError if none)."""
    for pattern, spec in _patterns():
        if pattern.match(key):
            return spec
    raise KeyError(f"{key!r} is not a declared KPI (thermalsim.metrics.registry.RUN_KPIS)")


def kpi_unit(key: str) -> str:
    """Unit of a KPI key, from its declaration ("" for an undeclared key)."""
    try:
        return kpi_spec(key).unit
    except KeyError:
        return ""


def expand_keys(spec: KpiSpec, room_ids: Sequence[str], tol_suffixes: Sequence[str]) -> Iterator[tuple[str, Ctx]]:
    """(key, context) for every instance of a template: rooms outer, tolerances inner."""
    rooms = list(enumerate(room_ids)) if spec.per_room else [(-1, "")]
    tols = list(enumerate(tol_suffixes)) if spec.per_tol else [(-1, "")]
    for r, room in rooms:
        for j, suffix in tols:
            yield spec.key.format(room=room, tol=suffix), Ctx(tick_h=0.0, room=r, tol=j)


def kpi_table_markdown() -> str:
    """The declared KPIs as a Markdown table (docs/kpis.md quotes it)."""
    def cell(text: str) -> str:
        return text.replace("|", "\\|")       # a '|' in a description would split the cell

    lines = ["| key | unit | what | equation | per day |", "|---|---|---|---|---|"]
    for s in RUN_KPIS:
        lines.append(f"| `{s.key}` | {cell(s.unit)} | {cell(s.description)} | {cell(s.equation)} | "
                     f"{'yes' if s.per_day else ''} |")
    return "\n".join(lines) + "\n"
