"""Valid messages of every registered type, built from the field metadata and the run shape.

Used by the codec tests, the fuzz test and the codec benchmarks (which add this folder to
``sys.path``). Everything is seeded: the same ``random.Random`` gives the same messages.
"""
from __future__ import annotations

import dataclasses
import random
import string
import typing
from typing import Any

from thermalsim.protocols.codec import message_types
from thermalsim.protocols.limits import FIELD_DIMENSIONS, RunShape, int_cap

#: the paper's building and the default MPC horizon: 5 rooms, 24 h in 10-min steps, one day
PAPER_SHAPE = RunShape(n_rooms=5, horizon_steps=144, n_ticks=2880)
TICK_S = 30


def _text(rng: random.Random, n: int) -> str:
    return "".join(rng.choice(string.ascii_letters + string.digits + "-_ ") for _ in range(n))


def _scalar(tp: Any, meta: dict[str, Any], rng: random.Random, widest: bool, max_str: int) -> Any:
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if tp is float:
        a = float(lo) if lo is not None else -1000.0
        b = float(hi) if hi is not None else a + 1000.0
        return b if widest else rng.uniform(a, b)
    if tp is int:
        a = int(lo) if lo is not None else 0
        b = int(hi) if hi is not None else (int_cap(meta.get("unit", "")) if widest else a + 1000)
        return b if widest else rng.randint(a, b)
    if tp is bool:
        return rng.random() < 0.5
    if tp is str:
        choices = meta.get("choices")
        if choices:
            return max(choices, key=lambda c: len(c.encode())) if widest else rng.choice(choices)
        return "x" * max_str if widest else _text(rng, rng.randint(0, 20))
    raise TypeError(tp)


def _value(tp: Any, meta: dict[str, Any], lengths: tuple[int, ...], rng: random.Random, widest: bool,
           max_str: int) -> Any:
    if typing.get_origin(tp) is tuple:
        inner = typing.get_args(tp)[0]
        return tuple(_value(inner, meta, lengths[1:], rng, widest, max_str) for _ in range(lengths[0]))
    return _scalar(tp, meta, rng, widest, max_str)


def sample_message(cls: type, shape: RunShape = PAPER_SHAPE, rng: random.Random | None = None, *,
                   widest: bool = False) -> Any:
    """A valid message of ``cls`` whose lists have the run's full dimensions.

    ``widest``: every value at its widest encoding (longest strings, extreme numbers): the
    message whose size the declared maximum must cover.
    """
    rng = rng or random.Random(0)
    hints = typing.get_type_hints(cls)
    dims = FIELD_DIMENSIONS.get(cls.SCHEMA_NAME, {})
    tick = shape.n_ticks if widest else rng.randint(0, shape.n_ticks)
    values: dict[str, Any] = {"run_id": "x" * shape.max_str_bytes if widest else "run-" + _text(rng, 6),
                              "tick": tick, "sim_time_s": tick * shape.tick_s,
                              "source": "x" * shape.max_str_bytes if widest else _text(rng, 8)}
    for f in dataclasses.fields(cls):
        if f.name in values:
            continue
        lengths = tuple(shape.dimension(d) for d in dims.get(f.name, ()))
        if f.name == "room_ids":
            values[f.name] = tuple(f"room{i}".ljust(shape.max_str_bytes, "x") if widest else f"room{i}"
                                   for i in range(shape.n_rooms))
        else:
            values[f.name] = _value(hints[f.name], dict(f.metadata), lengths, rng, widest, shape.max_str_bytes)
    return cls(**values)


def samples_of_every_type(shape: RunShape = PAPER_SHAPE, seed: int = 0) -> dict[str, Any]:
    rng = random.Random(seed)
    return {name: sample_message(cls, shape, rng) for name, cls in sorted(message_types().items())}
