"""decode's quick test (``codec._decode_quick``) changes nothing but speed.

For the common valid message decode runs one generated test over the decoded body instead of
one checker call per field; on any doubt it falls back to the explicit checkers. Both paths
must give the same message (same field values *and* types: 1 and 1.0 compare equal, so the
values are compared with their types) or the same ProtocolError, for every message type, the
fuzz corpus of tests/wire_fuzz.py, and hand-made edge cases (an int in a float field, an int
inside a list of floats, NaN, values on and just past a bound).
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
from typing import Any, Iterator

import msgpack
from wire_fuzz import fuzz_cases
from wire_samples import PAPER_SHAPE, samples_of_every_type

from thermalsim.protocols import ProtocolError, codec, decode, encode
from thermalsim.protocols.limits import GENERIC, WireLimits, limits_for

RUN = limits_for(PAPER_SHAPE)


def _typed(value: Any) -> Any:
    """A value with the type of every scalar in it, so 1 and 1.0 differ."""
    if isinstance(value, (tuple, list)):
        return (type(value).__name__, tuple(_typed(v) for v in value))
    return (type(value).__name__, repr(value))


def _outcome(payload: bytes, expected: type | None, limits: WireLimits) -> tuple[str, Any]:
    try:
        msg = decode(payload, expected, limits=limits)
    except ProtocolError as exc:
        return "error", str(exc)
    return "message", (type(msg).__name__, tuple((f.name, _typed(getattr(msg, f.name)))
                                                 for f in dataclasses.fields(msg)))


def _slow_context() -> Any:
    """A context in which every plan's quick test answers "not sure": decode runs the
    explicit checkers only."""
    @contextlib.contextmanager
    def ctx() -> Iterator[None]:
        saved = dict(codec._PLANS)
        for cls in codec.message_types().values():
            codec._PLANS[cls] = dataclasses.replace(codec._plan(cls), decode_quick=lambda body: None)
        try:
            yield
        finally:
            codec._PLANS.clear()
            codec._PLANS.update(saved)
    return ctx


def test_the_quick_test_accepts_a_valid_message_of_every_type() -> None:
    """Not a no-op: every type's valid sample takes the quick path, with the checkers' values."""
    for name, msg in samples_of_every_type().items():
        cls = type(msg)
        plan = codec._plan(cls)
        body = RUN.unpackb(encode(msg, limits=RUN))
        values = plan.decode_quick(body)
        assert values is not None, f"{name}: the quick test refused a valid message"
        assert values == tuple(getattr(msg, f) for f in plan.field_names), name
        assert decode(encode(msg), cls, limits=RUN) == msg


def test_quick_and_explicit_checks_agree_on_the_fuzz_corpus() -> None:
    ctx = _slow_context()
    n_messages = n_errors = 0
    cases = list(fuzz_cases(seed=20261215, n=4000))
    quick = [(_outcome(c.payload, c.expected, RUN), _outcome(c.payload, None, GENERIC)) for c in cases]
    with ctx():
        slow = [(_outcome(c.payload, c.expected, RUN), _outcome(c.payload, None, GENERIC)) for c in cases]
    for case, q, s in zip(cases, quick, slow):
        assert q == s, f"{case.kind} case {case.payload[:60]!r}: quick {q} != explicit {s}"
        n_messages += sum(o[0] == "message" for o in q)
        n_errors += sum(o[0] == "error" for o in q)
    assert n_messages > 200 and n_errors > 2000      # both outcomes exercised


def _edited(msg: Any, **fields: Any) -> bytes:
    """The wire form of ``msg`` with some fields replaced by raw (unvalidated) values."""
    body = msgpack.unpackb(encode(msg), raw=False)
    body.update(fields)
    return bytes(msgpack.packb(body, use_bin_type=True))


def _edge_payloads() -> Iterator[tuple[str, bytes, type]]:
    samples = samples_of_every_type()
    for name, msg in samples.items():
        cls = type(msg)
        hints = codec._hints(cls)
        for f in dataclasses.fields(cls):
            tp, meta = hints[f.name], codec._bounded(dict(f.metadata), hints[f.name])
            value = getattr(msg, f.name)
            lo, hi = meta.get("minimum"), meta.get("maximum")
            if tp is float:
                yield f"{name}.{f.name}=int", _edited(msg, **{f.name: int(value)}), cls
                yield f"{name}.{f.name}=nan", _edited(msg, **{f.name: math.nan}), cls
                yield f"{name}.{f.name}=bool", _edited(msg, **{f.name: True}), cls
                for bound in (lo, hi):
                    if bound is not None:
                        yield f"{name}.{f.name}=bound", _edited(msg, **{f.name: float(bound)}), cls
                        past = math.nextafter(float(bound), math.inf if bound == hi else -math.inf)
                        yield f"{name}.{f.name}=past", _edited(msg, **{f.name: past}), cls
            elif tp is int:
                yield f"{name}.{f.name}=float", _edited(msg, **{f.name: float(value)}), cls
                yield f"{name}.{f.name}=bool", _edited(msg, **{f.name: False}), cls
                yield f"{name}.{f.name}=hi+1", _edited(msg, **{f.name: int(hi) + 1}), cls
                yield f"{name}.{f.name}=lo", _edited(msg, **{f.name: int(lo)}), cls
            elif tp is str:
                yield f"{name}.{f.name}=int", _edited(msg, **{f.name: 3}), cls
                if "choices" in meta:
                    yield f"{name}.{f.name}=other", _edited(msg, **{f.name: "not-a-choice"}), cls
            elif tp is bool:
                yield f"{name}.{f.name}=int", _edited(msg, **{f.name: 1}), cls
            elif isinstance(value, tuple) and value:
                first = value[0]
                if isinstance(first, float):
                    yield f"{name}.{f.name}[0]=int", _edited(msg, **{f.name: [int(first), *value[1:]]}), cls
                    yield f"{name}.{f.name}[-1]=inf", _edited(msg, **{f.name: [*value[:-1], math.inf]}), cls
                    yield f"{name}.{f.name}[0]=str", _edited(msg, **{f.name: ["x", *value[1:]]}), cls
                elif isinstance(first, tuple) and first:
                    rows = [list(r) for r in value]
                    rows[-1][0] = int(rows[-1][0]) if isinstance(rows[-1][0], float) else rows[-1][0]
                    yield f"{name}.{f.name}[-1][0]=int", _edited(msg, **{f.name: rows}), cls
                    yield f"{name}.{f.name}[0]=scalar", _edited(msg, **{f.name: [1.0, *value[1:]]}), cls
                yield f"{name}.{f.name}=scalar", _edited(msg, **{f.name: 1.0}), cls
        yield f"{name}-unchanged", _edited(msg), cls              # the control case
        body = msgpack.unpackb(encode(msg), raw=False)
        body.pop(dataclasses.fields(cls)[-1].name)
        yield f"{name}-missing-last", bytes(msgpack.packb(body, use_bin_type=True)), cls


def test_quick_and_explicit_checks_agree_on_edge_cases() -> None:
    ctx = _slow_context()
    cases = list(_edge_payloads())
    quick = [_outcome(p, cls, RUN) for _, p, cls in cases]
    with ctx():
        slow = [_outcome(p, cls, RUN) for _, p, cls in cases]
    for (label, _, _), q, s in zip(cases, quick, slow):
        assert q == s, f"{label}: quick {q} != explicit {s}"
    kinds = {q[0] for q in quick}
    assert kinds == {"message", "error"}
    # the converting cases really are accepted (an int where a float is expected becomes a float)
    accepted = {label for (label, _, _), q in zip(cases, quick) if q[0] == "message"}
    assert any(label.endswith("=int") for label in accepted)
    assert any("[0]=int" in label for label in accepted)
