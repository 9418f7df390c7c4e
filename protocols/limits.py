"""Wire limits: how large each message of a run may be, derived from the run's shape.

A receiver must reject a hostile payload *before* it spends work on its elements (a 14 MB
day-plan took 10 s to reject when every element was checked first). So every message type
has a declared maximum encoded size, computed from the run's dimensions (rooms, forecast
horizon, samples per day) and the type's fields: ``decode`` compares ``len(payload)`` with it
before unpacking, hands msgpack its own limits (longest list, longest string, no binary or
extension values), and checks each list field's length before its elements.

``FIELD_DIMENSIONS`` says, for every list field of every message type, which run dimension
bounds each nesting level. A message type whose list fields are missing from it still
decodes, under ``GENERIC`` caps; ``tests/test_codec_limits.py`` fails until the table covers
every registered type, so a new field states its maximum where the others do.

Absolute caps hold in every run, with or without a shape: a ``tick``-unit integer is at most
``MAX_TICK`` and an ``s``-unit integer at most ``MAX_TIME_S`` (so simulated time in
nanoseconds fits the unsigned 64-bit MCAP time fields), every other integer fits a signed 64-bit
integer.
"""
from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
import functools
from functools import cached_property, lru_cache
from typing import Any, Callable, Mapping

import msgpack

#: largest simulated time in seconds: 1e10 s * 1e9 ns/s < 2**64 (MCAP log_time / publish_time)
MAX_TIME_S = 10**10
#: largest tick any message may carry: MAX_TIME_S at the project's 30-s tick (~317 years)
MAX_TICK = MAX_TIME_S // 30
#: every other integer field fits a signed 64-bit integer (numpy, pandas, Arrow)
MAX_INT = 2**63 - 1
MIN_INT = -(2**63)


def int_cap(unit: str) -> int:
    """The largest value an integer field of this unit may hold in any run."""
    return {"tick": MAX_TICK, "s": MAX_TIME_S}.get(unit, MAX_INT)


#: run dimensions a list field can be bounded by
DIMENSION_NAMES = ("rooms", "horizon", "day_samples")

#: schema name -> list field -> the dimension of each nesting level (outer first)
FIELD_DIMENSIONS: dict[str, dict[str, tuple[str, ...]]] = {
    "thermalsim.WeatherForecast": {"t_out_c": ("horizon",)},
    "thermalsim.OccupancyActual": {"room_ids": ("rooms",), "occupied": ("rooms",)},
    "thermalsim.OccupancyForecast": {"room_ids": ("rooms",), "occupied": ("rooms", "horizon")},
    "thermalsim.OccupancyDayPlan": {
        "room_ids": ("rooms",), "predicted": ("rooms", "day_samples"), "actual_source": ("rooms",),
        "predicted_source": ("rooms",), "achieved_error_pct": ("rooms",),
    },
    "thermalsim.RoomStates": {"room_ids": ("rooms",), "t_oc_c": ("rooms",), "t_un_c": ("rooms",)},
    "thermalsim.PlantState": {"room_ids": ("rooms",), "t_base_c": ("rooms",), "delta_k": ("rooms",)},
    "thermalsim.AhuCommand": {
        "room_ids": ("rooms",), "room_flow_m3_s": ("rooms",), "planned_heater_duty": ("rooms",),
        "planned_fan_effect_pmv": ("rooms",),
    },
    "thermalsim.AhuState": {"room_flow_m3_s": ("rooms",)},
}


@dataclass(frozen=True)
class RunShape:
    """The dimensions of one run that bound its messages.

    ``n_ticks``: ticks in the run (messages may carry ticks 0..n_ticks: the final stop is
    stamped n_ticks); ``tick_s``: seconds per tick; ``max_str_bytes``: the longest string
    field (UTF-8 bytes) any message may carry.
    """

    n_rooms: int
    horizon_steps: int
    n_ticks: int
    tick_s: int = 30
    day_samples: int = 2880
    max_str_bytes: int = 4096

    def __post_init__(self) -> None:
        for name in ("n_rooms", "horizon_steps", "n_ticks", "tick_s", "day_samples", "max_str_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"RunShape.{name} must be >= 1, got {getattr(self, name)}")
        if self.n_ticks > MAX_TICK or self.n_ticks * self.tick_s > MAX_TIME_S:
            raise ValueError(f"RunShape: {self.n_ticks} ticks of {self.tick_s} s exceed the wire time limits")

    def dimension(self, name: str) -> int:
        return {"rooms": self.n_rooms, "horizon": self.horizon_steps, "day_samples": self.day_samples}[name]


@dataclass(frozen=True)
class TypeLimits:
    """Limits of one message type: its largest encoding and the longest list per field level."""

    max_payload_bytes: int
    list_caps: Mapping[str, tuple[int, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class WireLimits:
    """What ``decode`` accepts. ``types`` maps schema names to their limits; a type not in it
    gets ``default_payload_bytes`` and ``max_array_len`` for every list level.

    ``tick_range``: inclusive (first, last) tick of the header field ``tick``; ``sim_time_s``
    must then lie in [first * tick_s, last * tick_s].
    """

    max_payload_bytes: int            # the largest of all types: checked before the type is known
    max_array_len: int
    max_str_bytes: int
    max_map_len: int
    default_payload_bytes: int
    tick_range: tuple[int, int] = (0, MAX_TICK)
    tick_s: int | None = None
    types: Mapping[str, TypeLimits] = field(default_factory=dict)

    @cached_property
    def unpackb(self) -> Callable[[bytes | bytearray | memoryview], Any]:
        """``msgpack.unpackb`` with msgpack's own limits: no binary or extension values at all;
        lists, strings and maps no longer than declared; map keys str/bytes only."""
        return functools.partial(msgpack.unpackb, raw=False, strict_map_key=True, use_list=True, max_bin_len=0,
                                 max_ext_len=0, max_array_len=self.max_array_len, max_str_len=self.max_str_bytes,
                                 max_map_len=self.max_map_len)

    @cached_property
    def _default_type(self) -> TypeLimits:
        return TypeLimits(self.default_payload_bytes)

    def for_type(self, schema: str) -> TypeLimits:
        """The limits of a message type (``default_payload_bytes`` for a type not declared)."""
        return self.types.get(schema) or self._default_type

    def with_tick_range(self, first: int, last: int) -> "WireLimits":
        """The same limits accepting only ticks first..last (a receiver's window)."""
        if not 0 <= first <= last <= self.tick_range[1]:
            raise ValueError(f"tick window {first}..{last} is not inside {self.tick_range}")
        return dataclasses.replace(self, tick_range=(first, last))


#: limits when no run shape is known (a receiver of a run always has one): generous enough for
#: any building this project simulates (a 1000-room day plan is ~3 MB), and a bound on the work
#: any payload can cost (~0.5 s for 4 MiB of one-byte elements; a run's limits cost microseconds)
GENERIC = WireLimits(
    max_payload_bytes=4 * 1024 * 1024, max_array_len=1 << 16, max_str_bytes=64 * 1024, max_map_len=256,
    default_payload_bytes=4 * 1024 * 1024,
)

# Canonical msgpack sizes (msgpack-python packs floats as float64 and ints in the shortest form).
_FLOAT_BYTES = 9
_INT_BYTES = 9
_HEADER_BYTES = 5           # str32 / array32 / map32 header: the widest


def _int_bytes(v: int) -> int:
    """Canonical msgpack size of an integer (fixint, then 8/16/32/64-bit forms); the largest
    of a range is at one of its ends."""
    if -32 <= v <= 127:
        return 1
    for bits, size in ((8, 2), (16, 3), (32, 5)):
        if (-(1 << (bits - 1)) <= v < 0) or (0 <= v < (1 << bits)):
            return size
    return _INT_BYTES


def _str_bytes(n_bytes: int) -> int:
    return _HEADER_BYTES + n_bytes


def _value_bound(tp: Any, meta: Mapping[str, Any], caps: tuple[int, ...], max_str: int) -> int:
    """Largest canonical encoding of one field value with list levels bounded by ``caps``."""
    if typing.get_origin(tp) is tuple:
        (inner, _ellipsis) = typing.get_args(tp)
        n, rest = caps[0], caps[1:]
        return _HEADER_BYTES + n * _value_bound(inner, meta, rest, max_str)
    if tp is float:
        return _FLOAT_BYTES
    if tp is int:
        lo, hi = meta.get("minimum"), meta.get("maximum")
        lo = MIN_INT if lo is None else int(lo)
        hi = int_cap(str(meta.get("unit", ""))) if hi is None else int(hi)
        return max(_int_bytes(lo), _int_bytes(hi))
    if tp is bool:
        return 1
    if tp is str:
        choices = meta.get("choices")
        if choices:
            return _str_bytes(max(len(c.encode()) for c in choices))
        return _str_bytes(max_str)
    raise TypeError(f"unsupported field type {tp}")  # pragma: no cover - schema definition error


def _list_depth(tp: Any) -> int:
    depth = 0
    while typing.get_origin(tp) is tuple:
        depth += 1
        tp = typing.get_args(tp)[0]
    return depth


def type_limits(cls: type[Any], shape: RunShape) -> TypeLimits:
    """The declared maximum of one message type in a run of ``shape``."""
    hints = typing.get_type_hints(cls)
    dims = FIELD_DIMENSIONS.get(cls.SCHEMA_NAME, {})
    total = _HEADER_BYTES + _str_bytes(len("schema")) + _str_bytes(len(cls.SCHEMA_NAME.encode()))
    total += _str_bytes(len("schema_version")) + _INT_BYTES
    caps_by_field: dict[str, tuple[int, ...]] = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        depth = _list_depth(tp)
        if depth:
            names = dims.get(f.name)
            if names is None or len(names) != depth:
                raise KeyError(f"{cls.SCHEMA_NAME}.{f.name}: no dimension declared for its {depth} list level(s) "
                               "in FIELD_DIMENSIONS")
            caps_by_field[f.name] = tuple(shape.dimension(n) for n in names)
        total += _str_bytes(len(f.name.encode()))
        total += _value_bound(tp, dict(f.metadata), caps_by_field.get(f.name, ()), shape.max_str_bytes)
    return TypeLimits(total, caps_by_field)


def run_limits(shape: RunShape, message_types: Mapping[str, type[Any]]) -> WireLimits:
    """Limits for every message type of a run; ticks 0..n_ticks."""
    types = {name: type_limits(cls, shape) for name, cls in message_types.items()}
    widest_map = max([len(dataclasses.fields(cls)) + 2 for cls in message_types.values()], default=2)
    return _assemble(shape, types, widest_map)


@lru_cache(maxsize=64)
def _cached(shape: RunShape, names: tuple[str, ...]) -> WireLimits:
    from thermalsim.protocols.codec import message_types
    all_types = message_types()
    return run_limits(shape, {n: all_types[n] for n in names})


def limits_for(shape: RunShape) -> WireLimits:
    """``run_limits`` over every registered message type (cached per shape)."""
    from thermalsim.protocols.codec import message_types
    return _cached(shape, tuple(sorted(message_types())))


def _assemble(shape: RunShape, types: Mapping[str, TypeLimits], widest_map: int) -> WireLimits:
    longest_list = max([shape.dimension(n) for n in DIMENSION_NAMES])
    largest = max([t.max_payload_bytes for t in types.values()], default=GENERIC.default_payload_bytes)
    return WireLimits(
        max_payload_bytes=largest, max_array_len=longest_list, max_str_bytes=shape.max_str_bytes,
        max_map_len=widest_map,
        default_payload_bytes=largest, tick_range=(0, shape.n_ticks), tick_s=shape.tick_s, types=dict(types),
    )
