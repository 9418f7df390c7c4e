"""The encoder's quick pre-test must never accept what the explicit field checkers refuse.

``encode`` first runs a cheap per-field test and uses the explicit checkers only when that
test doubts a value. Here every field of a valid message of every type is replaced by values
near and beyond its limits (NaN, infinities, bounds +- a little, wrong but convertible types,
lists for tuples, one bad element inside a list) and the outcome - bytes, or the error text -
is compared with the reference encoder: every field through the explicit checkers, tuples
turned into lists, then msgpack.
"""
from __future__ import annotations

import dataclasses
import math
import random
import sys
import typing
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from thermalsim.protocols.codec import ProtocolError, _plan, encode, message_types, pack_body

sys.path.insert(0, str(Path(__file__).parent))
from wire_samples import sample_message  # noqa: E402


def _as_lists(value: Any) -> Any:
    return [_as_lists(v) for v in value] if isinstance(value, tuple) else value


def reference_encode(msg: Any) -> bytes:
    """The encoder before the quick pre-test (git 20a3e93), with its final packing through
    ``pack_body`` (an integer beyond 64 bits is a ProtocolError there since, not OverflowError)."""
    for name, check in _plan(type(msg)).checkers:
        check(name, getattr(msg, name))
    post = getattr(msg, "check", None)
    if post is not None:
        post()
    cls = type(msg)
    body = {"schema": cls.SCHEMA_NAME, "schema_version": cls.SCHEMA_VERSION}
    for f in dataclasses.fields(cls):
        body[f.name] = _as_lists(getattr(msg, f.name))
    return pack_body(cls.SCHEMA_NAME, body)


def outcome(fn: Any, msg: Any) -> tuple[str, Any]:
    try:
        return "ok", fn(msg)
    except ProtocolError as exc:
        return "refused", str(exc)
    except Exception as exc:  # noqa: BLE001 - anything else must be the same in both
        return type(exc).__name__, str(exc)


def _variants(value: Any, meta: dict[str, Any]) -> list[Any]:
    lo, hi = meta.get("minimum"), meta.get("maximum")
    out: list[Any] = [None, True, "x", math.nan, math.inf, -math.inf, 0, 0.0, 1, -1, 10**30, np.float64(1.5),
                      np.int64(1)]
    for b in (lo, hi):
        if b is not None:
            out += [b, b - 1, b + 1, float(b), float(b) - 1e-9, float(b) + 1e-9]
    if isinstance(value, tuple):
        out += [list(value), (), value + value]
        for i in range(min(len(value), 2)):
            for bad in out[:13] + [list(value[i]) if isinstance(value[i], tuple) else value[i]]:
                out.append(value[:i] + (bad,) + value[i + 1:])
        if value and isinstance(value[0], tuple) and value[0]:
            for bad in (math.nan, -1, 2, True, 1.0):
                out.append(((bad,) + value[0][1:],) + value[1:])
    return out


def _with(msg: Any, name: str, value: Any) -> Any:
    new = object.__new__(type(msg))
    new.__dict__.update(msg.__dict__)
    new.__dict__[name] = value
    return new


def _field_variants(cls: type, base: Any) -> Iterator[tuple[str, Any, Any]]:
    """(field name, value, message) for every variant of every field of ``base`` (an integer
    field without a declared minimum is checked against 0, as the codec does)."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        meta = dict(f.metadata)
        if hints[f.name] is int or typing.get_args(hints[f.name])[:1] == (int,):
            meta.setdefault("minimum", 0)
        for v in _variants(getattr(base, f.name), meta):
            yield f.name, v, _with(base, f.name, v)


@pytest.mark.parametrize("schema", sorted(message_types()))
def test_quick_pretest_accepts_and_refuses_exactly_what_the_checkers_do(schema: str) -> None:
    cls = message_types()[schema]
    base = sample_message(cls, rng=random.Random(3))
    assert outcome(encode, base) == outcome(reference_encode, base)
    n_checked = 0
    for name, v, msg in _field_variants(cls, base):
        assert outcome(encode, msg) == outcome(reference_encode, msg), (name, v)
        n_checked += 1
    assert n_checked > 20


@pytest.mark.parametrize("schema", sorted(message_types()))
def test_encode_gives_bytes_or_a_protocol_error_for_any_field_value(schema: str) -> None:
    """The sending side is total too: an integer beyond 64 bits (10**30, -10**30) in any field
    is refused as a ProtocolError naming that field, never msgpack's OverflowError."""
    cls = message_types()[schema]
    base = sample_message(cls, rng=random.Random(3))
    for f in dataclasses.fields(cls):
        for v in (10**30, -10**30, 2**64):
            try:
                encode(_with(base, f.name, v))
            except ProtocolError as exc:
                assert exc.field.split(".")[0].split("[")[0] in (f.name, "<message>"), (f.name, str(exc))


@pytest.mark.parametrize("schema", sorted(message_types()))
def test_the_fused_encoder_gives_the_reference_bytes_or_hands_over(schema: str) -> None:
    """The generated per-class encoder (``_fused_encoder``) is what ``encode`` runs first: for a
    valid message it gives the reference bytes itself; for any value it doubts it returns None
    (the general path then names the field) - never other bytes, never a different error."""
    from thermalsim.protocols.codec import _fused_encoder, fused_encoder

    cls = message_types()[schema]
    fused = _fused_encoder(cls, _plan(cls))
    assert fused_encoder(cls) is fused       # the public accessor (the in-process driver's) is this one
    base = sample_message(cls, rng=random.Random(3))
    assert fused(base) == reference_encode(base)
    n_handed_over = 0
    for name, v, msg in _field_variants(cls, base):
        got = outcome(fused, msg)
        if got == ("ok", None):
            n_handed_over += 1
        else:
            assert got == outcome(reference_encode, msg), (name, v)
    assert n_handed_over > 10


@pytest.mark.parametrize("schema", sorted(message_types()))
def test_a_message_builder_builds_what_the_constructor_builds(schema: str) -> None:
    """``message_builder(cls)`` (the cores' hot-path constructor) gives, for the same fields by
    keyword or position, an instance equal to ``cls(...)``: same type, same ``__dict__`` in the
    same order, same hash and repr, same bytes; and it stays frozen."""
    import dataclasses as dc

    from thermalsim.protocols.codec import message_builder

    cls = message_types()[schema]
    base = sample_message(cls, rng=random.Random(5))
    values = {f.name: getattr(base, f.name) for f in dc.fields(cls)}
    build = message_builder(cls)
    assert build is not cls                      # every message class qualifies today
    for got in (build(**values), build(*values.values())):
        want = cls(**values)
        assert type(got) is cls and got == want and hash(got) == hash(want) and repr(got) == repr(want)
        assert list(got.__dict__.items()) == list(want.__dict__.items())
        assert encode(got) == encode(want)
        with pytest.raises(dc.FrozenInstanceError):
            got.tick = 0                         # type: ignore[misc]
    with pytest.raises(TypeError):
        build(**{**values, "not_a_field": 1})


@pytest.mark.parametrize("inner, meta", [
    (float, {"minimum": -50.0, "maximum": 80.0}), (float, {"minimum": 0.0}), (float, {"maximum": 1.0}), (float, {}),
    (int, {"minimum": 0, "maximum": 1}), (int, {}), (str, {}), (str, {"choices": ("off", "fan", "heater")}),
])
def test_the_unrolled_tuple_tests_accept_exactly_what_the_one_pass_test_does(inner: type, meta: dict[str, Any]) -> None:
    """``_ByLength``: per length (0 to past the unrolled ones), a valid tuple and the tuple with
    each position in turn replaced by each bad value - the same verdict as ``_elements_quick``."""
    from thermalsim.protocols.codec import MAX_UNROLLED, _elements_quick, _tuple_tests

    tests = _tuple_tests(inner, meta)
    one_pass = _elements_quick(inner, meta, tuple)
    assert one_pass is not None
    good = {float: 0.5, int: 1, str: "fan"}[inner]
    bad_values = [math.nan, math.inf, -math.inf, -1e9, 1e9, -50.0 - 1e-9, 80.0 + 1e-9, 1.0 + 1e-9, -1e-300, 0, 1, 2, -1,
                  True, 2**70, "x", "off", "heater", None, np.float64(0.5), np.int64(1), (0.5,)]
    n_refused = 0
    for n in range(MAX_UNROLLED + 4):
        valid = (good,) * n
        assert tests[n](valid) and one_pass(valid)
        for pos in range(n):
            for bad in bad_values:
                v = valid[:pos] + (bad,) + valid[pos + 1:]
                assert tests[n](v) == one_pass(v), (n, pos, bad)
                n_refused += not one_pass(v)
    assert n_refused > 100
