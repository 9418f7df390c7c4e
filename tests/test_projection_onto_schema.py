"""The controller's projection onto the schema bounds (``project_onto_schema``) on Python floats
equals the numpy form it replaced (np.clip per field, moves found with np.flatnonzero) bit for
bit: values, reported moves and their text - over random values, both bounds, NaN,
infinities and signed zeros (a command's bytes are pinned by the golden recordings)."""
from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import numpy as np

from thermalsim.protocols import AhuCommand, AhuState
from thermalsim.services.controller.core import PROJECTION_REPORT_TOL, clip_to, project_onto_schema


def numpy_projection(cls: type, values: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The projection as it was (git e2bc7b3), on numpy arrays."""
    out = dict(values)
    moved: list[str] = []
    for f in dataclasses.fields(cls):
        lo, hi = f.metadata.get("minimum"), f.metadata.get("maximum")
        if f.name not in out or (lo is None and hi is None):
            continue
        v = out[f.name]
        scalar = isinstance(v, float)
        if not scalar and not (isinstance(v, tuple) and all(isinstance(x, float) for x in v)):
            continue
        arr = np.asarray([v] if scalar else v, dtype=float)
        with np.errstate(invalid="ignore"):
            clipped = np.clip(arr, -np.inf if lo is None else lo, np.inf if hi is None else hi)
            for i in np.flatnonzero(np.abs(clipped - arr) > PROJECTION_REPORT_TOL):
                moved.append(f"{f.name}{'' if scalar else f'[{i}]'} {float(arr[i])!r}->{float(clipped[i])!r}")
        out[f.name] = float(clipped[0]) if scalar else tuple(float(x) for x in clipped)
    return out, moved


def _bits(values: dict[str, Any]) -> dict[str, Any]:
    def one(x: Any) -> Any:
        return np.float64(x).tobytes() if isinstance(x, float) else x
    return {k: tuple(one(x) for x in v) if isinstance(v, tuple) else one(v) for k, v in values.items()}


EDGES = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 1e-10, -1e-10, 1e300, -1e300, 5e-324]


def test_clip_to_is_np_clip_bit_for_bit() -> None:
    for lo, hi in ((0.0, 1.0), (-math.inf, 0.0), (0.0, math.inf), (-2.5, 3.0), (-0.0, 0.0)):
        for x in EDGES + [lo, hi, lo - 1e-9, hi + 1e-9]:
            want = float(np.clip(x, lo, hi))
            assert np.float64(clip_to(x, lo, hi)).tobytes() == np.float64(want).tobytes(), (x, lo, hi)


def test_projection_equals_the_numpy_form() -> None:
    rng = random.Random(11)
    n_moved = 0
    for cls in (AhuCommand, AhuState):
        fields = [f for f in dataclasses.fields(cls)
                  if f.metadata.get("minimum") is not None or f.metadata.get("maximum") is not None]
        for _ in range(400):
            values: dict[str, Any] = {}
            for f in fields:
                lo, hi = f.metadata.get("minimum"), f.metadata.get("maximum")
                span = [x for x in (lo, hi) if x is not None]

                def draw() -> float:
                    if rng.random() < 0.3:
                        return rng.choice(EDGES + [float(b) + d for b in span for d in (-1e-9, 0.0, 1e-9, -1.0, 1.0)])
                    return rng.uniform(min(span) - 5.0, max(span) + 5.0)
                tp = f.type if isinstance(f.type, str) else str(f.type)
                if "tuple" in tp:
                    values[f.name] = tuple(draw() for _ in range(rng.randrange(0, 6)))
                elif "float" in tp:
                    values[f.name] = draw()
                else:
                    values[f.name] = rng.randrange(0, 50)      # an int field: left as it is by both
            got, got_moved = project_onto_schema(cls, values)
            want, want_moved = numpy_projection(cls, values)
            assert _bits(got) == _bits(want) and got_moved == want_moved
            n_moved += len(got_moved)
    assert n_moved > 100
