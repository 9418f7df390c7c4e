"""Validating msgpack codec and JSON Schemas, driven by the message dataclasses' field metadata.

A message type is a frozen dataclass with ``SCHEMA_NAME`` and ``SCHEMA_VERSION`` class
attributes; each field may carry metadata ``unit``, ``minimum``, ``maximum``, ``description``,
``choices``. Supported field types: int, float, str, bool, tuple[T, ...] and
tuple[tuple[T, ...], ...] of int/float/str (lists on the wire).

On the wire a message is a msgpack map: ``{"schema": name, "schema_version": v, <fields>}``.
Decoding turns any byte string into a message or a ProtocolError naming the schema and field,
nothing else. Before looking at any element it checks the wire limits
(``thermalsim.protocols.limits``: payload bytes per message type, list and string lengths, no
binary or extension values, map keys str and unique, the run's tick window); then it rejects
unknown or missing fields, wrong types, NaN/inf, out-of-range values (every integer has a
maximum, so a tick of 10**9 cannot reach the MCAP writer), a schema name other than the one the
topic expects, and a schema version other than ours. Error messages never render an untrusted
value whole (a list nested 1000 deep is shown as ``[[[...]]]``).
"""
from __future__ import annotations

import dataclasses
import math
import operator
import reprlib
import threading
import typing
from dataclasses import dataclass
from typing import Any, TypeVar

import msgpack

from thermalsim.protocols.limits import GENERIC, MIN_INT, TypeLimits, WireLimits, int_cap

T = TypeVar("T")

_REGISTRY: dict[str, type[Any]] = {}


class ProtocolError(ValueError):
    """A message failed validation. ``field`` is the dotted field path (or "<message>")."""

    def __init__(self, schema: str, field: str, reason: str):
        self.schema = schema
        self.field = field
        self.reason = reason
        super().__init__(f"{schema}: field '{field}': {reason}")


def register(cls: type[T]) -> type[T]:
    """Class decorator: add a message dataclass to the registry."""
    name = getattr(cls, "SCHEMA_NAME")
    if name in _REGISTRY:
        raise RuntimeError(f"duplicate schema name {name}")
    _REGISTRY[name] = cls
    return cls


def message_types() -> dict[str, type[Any]]:
    return dict(_REGISTRY)


def _hints(cls: type[Any]) -> dict[str, Any]:
    return _plan(cls).hints


def _brief(value: Any) -> str:
    """A short, recursion-safe rendering of an untrusted value for an error message."""
    return _REPR.repr(value)


def _make_repr() -> reprlib.Repr:
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxstring, r.maxother = 2, 4, 4, 4, 40, 40
    return r


_REPR = _make_repr()


def _bounded(meta: dict[str, Any], tp: Any) -> dict[str, Any]:
    """Field metadata with the absolute integer caps made explicit (``limits.int_cap``)."""
    if tp is int:
        out = dict(meta)
        if out.get("maximum") is None:
            out["maximum"] = int_cap(str(meta.get("unit", "")))
        if out.get("minimum") is None:
            out["minimum"] = MIN_INT
        return out
    return meta


def _check_scalar(schema: str, path: str, kind: type, value: Any, meta: dict[str, Any]) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ProtocolError(schema, path, f"expected bool, got {type(value).__name__}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(schema, path, f"expected int, got {type(value).__name__}")
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProtocolError(schema, path, f"expected number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise ProtocolError(schema, path, f"must be finite, got {value}")
    elif kind is str:
        if not isinstance(value, str):
            raise ProtocolError(schema, path, f"expected str, got {type(value).__name__}")
        if "choices" in meta and value not in meta["choices"]:
            raise ProtocolError(schema, path, f"must be one of {list(meta['choices'])}, got {_brief(value)}")
        return value
    else:  # pragma: no cover - schema definition error
        raise TypeError(f"unsupported field type {kind}")
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if lo is not None and value < lo:
        raise ProtocolError(schema, path, f"{value} is below the minimum {lo} {meta.get('unit', '')}".rstrip())
    if hi is not None and value > hi:
        raise ProtocolError(schema, path, f"{value} is above the maximum {hi} {meta.get('unit', '')}".rstrip())
    return value


Checker = typing.Callable[[str, Any], Any]


def _fast_scalar(schema: str, tp: Any, meta: dict[str, Any]) -> typing.Callable[[str, Any], Any]:
    """A checker for the common valid case; any doubt falls back to the explicit checker."""
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if tp is float:
        def check_float(path: str, v: Any) -> Any:
            if type(v) is float and math.isfinite(v) and (lo is None or v >= lo) and (hi is None or v <= hi):
                return v
            return _check_scalar(schema, path, float, v, meta)
        return check_float
    if tp is int:
        assert lo is not None and hi is not None     # every integer field has both bounds (_bounded)
        lo_i, hi_i = int(lo), int(hi)

        def check_int(path: str, v: Any) -> Any:
            if type(v) is int and lo_i <= v <= hi_i:
                return v
            return _check_scalar(schema, path, int, v, meta)
        return check_int
    return lambda path, v: _check_scalar(schema, path, tp, v, meta)


def _compile(schema: str, tp: Any, meta: dict[str, Any]) -> Checker:
    if typing.get_origin(tp) is tuple:
        (inner, _e) = typing.get_args(tp)
        item = _compile(schema, inner, meta)

        def check_list(path: str, value: Any) -> Any:
            if not isinstance(value, (list, tuple)):
                raise ProtocolError(schema, path, f"expected a list, got {type(value).__name__}")
            try:
                return tuple([item("", v) for v in value])
            except ProtocolError:   # check again, element by element, to name the bad one
                return tuple([item(f"{path}[{i}]", v) for i, v in enumerate(value)])

        return check_list
    return _fast_scalar(schema, tp, _bounded(meta, tp))


Quick = typing.Callable[[Any], bool]


_ONLY: dict[type, frozenset[type]] = {kind: frozenset((kind,)) for kind in (int, float, str, bool)}


def _all_of_type(values: typing.Sequence[Any], kind: type) -> bool:
    """Every element is exactly of type ``kind`` (not a subclass: bool is not an int here)."""
    return _ONLY[kind].issuperset(map(type, values))


def _floats_in_range(v: Any, seq: type[typing.Sequence[Any]], lo: float | None, hi: float | None) -> bool:
    """``v`` is a ``seq`` (tuple: a value about to be encoded; list: a decoded msgpack array) of
    floats the explicit checker accepts unchanged: every element exactly a float, finite, within
    the bounds. One call, so the generated class tests use it too."""
    if type(v) is not seq:
        return False
    if not v:
        return True
    # a finite sum means no element is NaN or infinite, so min and max are meaningful
    return (_all_of_type(v, float) and math.isfinite(sum(v)) and (lo is None or min(v) >= lo)
            and (hi is None or max(v) <= hi))


def _elements_quick(inner: Any, meta: dict[str, Any], seq: type[typing.Sequence[Any]]) -> Quick | None:
    """The quick test of a ``seq`` (tuple to encode, list decoded) whose elements are ``inner``
    (float, int or str with the field's bounds or choices); None: no quick test for it."""
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if inner is float:
        return lambda v: _floats_in_range(v, seq, lo, hi)
    if inner is int:
        bounded = _bounded(meta, int)
        lo_n, hi_n = bounded["minimum"], bounded["maximum"]
        return lambda v: type(v) is seq and (not v or (_all_of_type(v, int) and lo_n <= min(v) and max(v) <= hi_n))
    if inner is str:
        if "choices" in meta:
            allowed = frozenset(meta["choices"])
            return lambda v: type(v) is seq and _all_of_type(v, str) and allowed.issuperset(v)
        return lambda v: type(v) is seq and _all_of_type(v, str)
    return None


def _quick(tp: Any, meta: dict[str, Any]) -> Quick:
    """A predicate that is True only for a value the explicit checker accepts unchanged (exact
    types, finite, in range) - a cheap pre-test for encoding; False means "check it properly"."""
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if typing.get_origin(tp) is tuple:
        (inner, _e) = typing.get_args(tp)
        if typing.get_origin(inner) is tuple:
            row = _quick(inner, meta)
            return lambda v: type(v) is tuple and all(row(r) for r in v)
        return _elements_quick(inner, meta, tuple) or (lambda v: False)
    if tp is float:
        if lo is not None and hi is not None:
            return lambda v: type(v) is float and lo <= v <= hi
        return lambda v: (type(v) is float and math.isfinite(v) and (lo is None or v >= lo)
                          and (hi is None or v <= hi))
    if tp is int:
        lo_i, hi_i = meta["minimum"], meta["maximum"]
        return lambda v: type(v) is int and lo_i <= v <= hi_i
    if tp is str:
        if "choices" in meta:
            choices = frozenset(meta["choices"])
            return lambda v: type(v) is str and v in choices
        return lambda v: type(v) is str
    if tp is bool:
        return lambda v: type(v) is bool
    return lambda v: False


def _quick_terms(hints: dict[str, Any], fields: tuple[dataclasses.Field[Any], ...], per_field: tuple[Quick, ...],
                 env: dict[str, Any]) -> list[str]:
    """The quick test of each field as a Python expression on ``v0``, ``v1``, ... (the field
    values in definition order), its constants put in ``env``: the scalar tests inlined, a
    tuple of scalars through its test unrolled for its length (``_ByLength``), anything else
    (tuples of tuples) through its per-field test."""
    # a comparison with a finite bound is False for NaN, and ``x < inf`` False for inf: an
    # open side is bounded by an infinity, so every float test is one chained comparison
    env.update({"tuple": tuple, "INF": math.inf})
    terms: list[str] = []
    for i, f in enumerate(fields):
        tp = hints[f.name]
        meta = _bounded(dict(f.metadata), tp)
        lo, hi = meta.get("minimum"), meta.get("maximum")
        v = f"v{i}"
        inner = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else None
        if tp is int:
            assert lo is not None and hi is not None     # every integer field has both bounds (_bounded)
            env[f"lo{i}"], env[f"hi{i}"] = int(lo), int(hi)
            terms.append(f"(type({v}) is int and lo{i} <= {v} <= hi{i})")
        elif tp is float:
            low = f"lo{i} <=" if lo is not None else "-INF <"
            high = f"<= hi{i}" if hi is not None else "< INF"
            env[f"lo{i}"], env[f"hi{i}"] = (float(lo) if lo is not None else None), (float(hi) if hi is not None
                                                                                       else None)
            terms.append(f"(type({v}) is float and {low} {v} {high})")
        elif tp is str and "choices" not in meta:
            terms.append(f"type({v}) is str")
        elif tp is str:
            env[f"ch{i}"] = frozenset(meta["choices"])
            terms.append(f"(type({v}) is str and {v} in ch{i})")
        elif tp is bool:
            terms.append(f"type({v}) is bool")
        elif inner in (float, int, str):
            # a tuple of scalars: the test unrolled for its length (``_ByLength``), looked up by it
            env[f"u{i}"] = _tuple_tests(inner, meta)
            terms.append(f"(type({v}) is tuple and u{i}[len({v})]({v}))")
        else:
            env[f"q{i}"] = per_field[i]
            terms.append(f"q{i}({v})")
    return terms


#: tuples up to this length get an unrolled test (``_ByLength``); longer ones the one-pass test
MAX_UNROLLED = 16


class _ByLength(dict[int, Quick]):
    """The quick test of a tuple of scalars of one kind and bounds, by the tuple's length: for
    a length up to ``MAX_UNROLLED`` a generated function that unpacks the tuple and tests each
    element in one chained comparison (``lo <= x <= hi``: False for NaN; an open side is an
    infinity, so inf is refused as the finite-sum test refuses it) - accepting exactly what
    the one-pass test ``_elements_quick`` accepts (test_codec_encode_quick.py holds the two
    equal for every length), without its four passes (``map(type)``, sum, min, max) over the
    tuple. Lengths are built on first use (a run's tuples have a handful of lengths)."""

    def __init__(self, inner: type, meta: dict[str, Any]):
        super().__init__()
        self.inner = inner
        self.meta = meta
        self.general: Quick = _elements_quick(inner, meta, tuple) or (lambda v: False)

    def __missing__(self, n: int) -> Quick:
        if n > MAX_UNROLLED:
            return self.general                     # not kept: one entry per short length only
        inner, meta = self.inner, self.meta
        env: dict[str, Any] = {"INF": math.inf}
        if inner is str:
            if "choices" in meta:
                env["CH"] = frozenset(meta["choices"])
                term = "(type({x}) is str and {x} in CH)"
            else:
                term = "type({x}) is str"
        else:
            bounded = _bounded(meta, inner)
            lo, hi = bounded.get("minimum"), bounded.get("maximum")
            env["LO"] = -math.inf if lo is None else (int(lo) if inner is int else lo)
            env["HI"] = math.inf if hi is None else (int(hi) if inner is int else hi)
            low = "-INF <" if lo is None else "LO <="
            high = "< INF" if hi is None else "<= HI"
            term = f"(type({{x}}) is {inner.__name__} and {low} {{x}} {high})"
        names = [f"a{j}" for j in range(n)]
        src = ("def test(v):\n" + (f"    {', '.join(names)}, = v\n" if n else "")
               + "    return (" + ("\n            and ".join(term.format(x=x) for x in names) or "True") + ")\n")
        exec(compile(src, f"<quick test of {n} x {inner.__name__}>", "exec"), env)
        test: Quick = env["test"]
        self[n] = test
        return test


_TUPLE_TESTS: dict[tuple[Any, ...], _ByLength] = {}   # a cache: one per (kind, bounds, choices)


def _tuple_tests(inner: type, meta: dict[str, Any]) -> _ByLength:
    """The ``_ByLength`` tests of tuples of ``inner`` under a field's bounds and choices,
    shared by every field with the same ones."""
    choices = meta.get("choices")
    key = (inner, meta.get("minimum"), meta.get("maximum"), None if choices is None else tuple(choices))
    tests = _TUPLE_TESTS.get(key)
    if tests is None:
        tests = _TUPLE_TESTS[key] = _ByLength(inner, meta)
    return tests


def _class_quick(schema: str, hints: dict[str, Any], fields: tuple[dataclasses.Field[Any], ...],
                 per_field: tuple[Quick, ...]) -> typing.Callable[[tuple[Any, ...]], bool]:
    """All of a class's ``_quick`` tests as one generated function of the field values
    (``_quick_terms``, no call per field). Built once per class, like the dataclass's own methods."""
    env: dict[str, Any] = {}
    terms = _quick_terms(hints, fields, per_field, env)
    unpack = "".join(f"v{i}, " for i in range(len(fields)))
    src = ("def quick(v):\n" + (f"    {unpack}= v\n" if fields else "")
           + "    return (" + "\n            and ".join(terms or ["True"]) + ")\n")
    exec(compile(src, f"<quick test of {schema}>", "exec"), env)
    fn: typing.Callable[[tuple[Any, ...]], bool] = env["quick"]
    return fn


def _fused_encoder(cls: type[Any], plan: "_Plan") -> typing.Callable[[Any], bytes | None]:
    """``encode`` of one class without limits as one generated function: read the fields, run
    the class's quick test (``_quick_terms``) and its cross-field ``check``, pack the fields as
    the interleaved key/value list behind the precomputed map header (``_WireLayout``) - the
    same bytes as the general path. None where the quick test doubts a value or msgpack
    refuses one: ``encode`` then takes the general path, whose checkers name the field."""
    wire = _WIRE.get(cls) or _wire_layout(cls, plan)
    fields = dataclasses.fields(cls)
    env: dict[str, Any] = {"_packer": _packer, "PREFIX": wire.prefix, "SKIP": wire.skip, "PACKERS": _PACKERS}
    terms = _quick_terms(plan.hints, fields, plan.quick, env)
    loads = "".join(f"    v{i} = msg.{f.name}\n" for i, f in enumerate(fields))
    flat = ", ".join(f"{f.name!r}, v{i}" for i, f in enumerate(fields))
    # PACKERS.__dict__: the calling thread's attributes of the threading.local (``_packer`` inlined)
    src = ("def encode_fused(msg):\n" + loads
           + "    if not (" + "\n            and ".join(terms or ["True"]) + "):\n        return None\n"
           + ("    msg.check()\n" if plan.has_check else "")
           + "    try:\n"
           + f"        return PREFIX + (PACKERS.__dict__.get('packer') or _packer()).pack([{flat}])[SKIP:]\n"
           + "    except (OverflowError, TypeError, ValueError):\n        return None\n")
    exec(compile(src, f"<encoder of {cls.SCHEMA_NAME}>", "exec"), env)
    fn: typing.Callable[[Any], bytes | None] = env["encode_fused"]
    _FUSED[cls] = fn
    return fn


_FUSED: dict[type[Any], typing.Callable[[Any], bytes | None]] = {}   # a cache, filled on first encode


def fused_encoder(cls: type[Any]) -> typing.Callable[[Any], bytes | None]:
    """The generated encoder ``encode`` uses for a message of exactly class ``cls`` (no
    limits): its bytes, or None where it doubts a value - then call ``encode``, which names
    the field. For a hot path that knows the class of what it encodes."""
    return _FUSED.get(cls) or _fused_encoder(cls, _PLANS.get(cls) or _plan(cls))


def message_builder(cls: type[T]) -> typing.Callable[..., T]:
    """A constructor of message class ``cls`` for hot paths: called with the fields (by keyword
    or in definition order) it returns what ``cls(...)`` returns - an instance equal to it, with
    the same ``__dict__`` in the same order. A frozen dataclass's generated ``__init__`` sets
    each field through ``object.__setattr__`` (a call per field); this generated twin fills the
    new instance's ``__dict__`` directly, as ``decode`` builds the messages it checked. Only for
    a class whose ``__init__`` does nothing else (no ``__post_init__``, no slots, no defaults,
    every field in it): for any other class it is the class itself. Nothing is checked here,
    as the dataclass checks nothing: ``encode`` validates every message it sends."""
    built = _BUILDERS.get(cls)
    if built is not None:
        return built
    plan = _PLANS.get(cls) or _plan(cls)
    message_class: Any = cls                 # a message dataclass with SCHEMA_NAME
    fields = dataclasses.fields(message_class)
    plain = plan.direct_init and all(f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                                     for f in fields)
    fn: typing.Callable[..., T]
    if not plain:
        fn = cls
    else:
        names = [f.name for f in fields]
        src = (f"def build_{cls.__name__}({', '.join(names)}):\n    msg = NEW(CLS)\n    d = msg.__dict__\n"
               + "".join(f"    d[{name!r}] = {name}\n" for name in names) + "    return msg\n")
        env: dict[str, Any] = {"NEW": object.__new__, "CLS": cls}
        exec(compile(src, f"<builder of {message_class.SCHEMA_NAME}>", "exec"), env)
        fn = env[f"build_{cls.__name__}"]
    _BUILDERS[cls] = fn
    return fn


_BUILDERS: dict[type[Any], typing.Callable[..., Any]] = {}   # a cache, one builder per class


def _decode_quick(schema: str, hints: dict[str, Any], fields: tuple[dataclasses.Field[Any], ...]
                  ) -> typing.Callable[[dict[Any, Any]], tuple[Any, ...] | None]:
    """Every field check of a decoded body as one generated function (the decode-side twin of
    ``_class_quick``): the field values, converted as the explicit checkers convert them
    (arrays to tuples), if every value is exactly of its type, finite and in range - else
    None, and the caller runs the explicit checkers, which find and name what is wrong. So
    the quick test only ever accepts what the checkers accept, with the same values, and
    every error comes from the checkers. A missing field is None too (a KeyError)."""
    env: dict[str, Any] = {"isfinite": math.isfinite, "tuple": tuple}
    loads: list[str] = []
    terms: list[str] = []
    outs: list[str] = []
    for i, f in enumerate(fields):
        tp = hints[f.name]
        meta = _bounded(dict(f.metadata), tp)
        lo, hi = meta.get("minimum"), meta.get("maximum")
        v = f"v{i}"
        loads.append(f"{v} = b[{f.name!r}]")
        out = v
        if tp is int:
            assert lo is not None and hi is not None     # every integer field has both bounds (_bounded)
            env[f"lo{i}"], env[f"hi{i}"] = int(lo), int(hi)
            terms.append(f"type({v}) is int and lo{i} <= {v} <= hi{i}")
        elif tp is float:
            env[f"lo{i}"], env[f"hi{i}"] = lo, hi
            if lo is not None and hi is not None:
                terms.append(f"type({v}) is float and lo{i} <= {v} <= hi{i}")
            else:
                terms.append(f"type({v}) is float and isfinite({v})"
                             + (f" and {v} >= lo{i}" if lo is not None else "")
                             + (f" and {v} <= hi{i}" if hi is not None else ""))
        elif tp is str:
            if "choices" in meta:
                env[f"ch{i}"] = frozenset(meta["choices"])
                terms.append(f"type({v}) is str and {v} in ch{i}")
            else:
                terms.append(f"type({v}) is str")
        elif tp is bool:
            terms.append(f"type({v}) is bool")
        elif typing.get_origin(tp) is tuple:
            (inner, _e) = typing.get_args(tp)
            if typing.get_origin(inner) is tuple:
                row = _elements_quick(typing.get_args(inner)[0], meta, list)
                if row is None:
                    terms.append("False")
                else:
                    env[f"row{i}"] = row
                    terms.append(f"type({v}) is list and all(map(row{i}, {v}))")
                    out = f"tuple(map(tuple, {v}))"
            else:
                items = _elements_quick(inner, meta, list)
                if items is None:
                    terms.append("False")
                else:
                    env[f"q{i}"] = items
                    terms.append(f"q{i}({v})")
                    out = f"tuple({v})"
        else:
            terms.append("False")
        outs.append(out)
    body = "\n".join(f"        {line}" for line in loads) if loads else "        pass"
    src = ("def quick(b):\n    try:\n" + body + "\n    except KeyError:\n        return None\n"
           "    if not (" + ("\n            and ".join(f"({t})" for t in terms) or "True") + "):\n        return None\n"
           "    return (" + "".join(f"{o}, " for o in outs) + ")\n")
    exec(compile(src, f"<decode quick test of {schema}>", "exec"), env)
    fn: typing.Callable[[dict[Any, Any]], tuple[Any, ...] | None] = env["quick"]
    return fn


def _checkers(cls: type[Any]) -> tuple[tuple[str, Checker], ...]:
    return _plan(cls).checkers


def _field_names(cls: type[Any]) -> tuple[str, ...]:
    return _plan(cls).field_names


def validate(msg: Any) -> None:
    """Check a message object's field values (types, finiteness, ranges); raise ProtocolError."""
    cls = type(msg)
    plan = _PLANS.get(cls) or _plan(cls)
    _validate_values(plan, msg, plan.getter(msg))


def _validate_values(plan: "_Plan", msg: Any, values: tuple[Any, ...]) -> None:
    """``validate`` on the field values already read: the quick test accepts the common valid
    message; anything it doubts goes through the explicit checkers, which name the bad field."""
    if not plan.quick_all(values):
        for name, check in plan.checkers:
            check(name, getattr(msg, name))
    if plan.has_check:                   # the class's cross-field check (looked up once per class)
        msg.check()


def pack_body(schema: str, body: dict[str, Any]) -> bytes:
    """msgpack bytes of a validated message body; a value msgpack cannot represent (an integer
    beyond 64 bits, e.g. 10**30 given to a float field without a maximum) is a ProtocolError
    naming its field, never msgpack's OverflowError."""
    try:
        raw: bytes = msgpack.packb(body, use_bin_type=True)
    except (OverflowError, TypeError, ValueError) as exc:
        for name, value in body.items():
            try:
                msgpack.packb(value, use_bin_type=True)
            except (OverflowError, TypeError, ValueError):
                raise ProtocolError(schema, name, f"cannot be encoded as msgpack ({exc})") from None
        raise ProtocolError(schema, "<message>", f"cannot be encoded as msgpack ({exc})") from None
    return raw


def encode(msg: Any, *, limits: WireLimits | None = None) -> bytes:
    """Validate and encode a message to msgpack bytes (deterministic: fields in definition order).

    ``limits``: also refuse what a receiver under these limits would refuse (too large, a list
    too long, a tick outside the run), so a publisher learns of it here rather than through a
    message that never arrives. Tuples go on the wire as msgpack arrays, as lists do.
    """
    cls = type(msg)
    if limits is None:                      # the common case: one generated function per class
        fused = _FUSED.get(cls) or _fused_encoder(cls, _PLANS.get(cls) or _plan(cls))
        fused_raw = fused(msg)
        if fused_raw is not None:
            return fused_raw
    plan = _PLANS.get(cls) or _plan(cls)
    values = plan.getter(msg)
    _validate_values(plan, msg, values)
    if limits is None:
        wire = _WIRE.get(cls) or _wire_layout(cls, plan)
        flat = wire.template.copy()
        flat[1::2] = values
        try:
            packed: bytes = _packer().pack(flat)
        except (OverflowError, TypeError, ValueError):
            pass                         # pack_body below names the field msgpack cannot represent
        else:
            return wire.prefix + packed[wire.skip:]
    body: dict[str, Any] = dict(zip(plan.wire_keys, (cls.SCHEMA_NAME, cls.SCHEMA_VERSION, *values)))
    raw = pack_body(cls.SCHEMA_NAME, body)
    if limits is not None:
        _check_limits(cls.SCHEMA_NAME, body, limits, len(raw))
    return raw


@dataclass(frozen=True)
class _WireLayout:
    """How ``encode`` packs one message class without building a dict per message.

    A msgpack map is its header followed by key, value, key, value ...; an array of the same
    keys and values interleaved is an array header followed by the same bytes. So the fields
    are packed as the list [key1, value1, key2, value2, ...] (one C call), its array header
    (``skip`` bytes) is dropped, and ``prefix`` - the map header and the constant
    "schema"/"schema_version" entries - is put in front: byte for byte what packing the map
    gives (tests/test_codec_encode_quick.py compares the two for every message type)."""

    template: list[Any]        # [key1, None, key2, None, ...]: the field keys, values to fill in
    prefix: bytes              # map header + "schema": name + "schema_version": version
    skip: int                  # bytes of the packed list's array header


_WIRE: dict[type[Any], _WireLayout] = {}   # a cache, filled on first encode of each class
_PACKERS = threading.local()               # one msgpack Packer per thread (a Packer is not thread-safe)


def _packer() -> msgpack.Packer:
    packer: msgpack.Packer | None = getattr(_PACKERS, "packer", None)
    if packer is None:
        packer = _PACKERS.packer = msgpack.Packer(use_bin_type=True)
    return packer


def _wire_layout(cls: type[Any], plan: "_Plan") -> _WireLayout:
    keys = plan.wire_keys[2:]
    template: list[Any] = [None] * (2 * len(keys))
    template[0::2] = keys
    n_entries = len(keys) + 2
    header = msgpack.packb({i: 0 for i in range(n_entries)})[:-2 * n_entries]     # keys and values 0..: 1 byte each
    constant = msgpack.packb(["schema", cls.SCHEMA_NAME, "schema_version", cls.SCHEMA_VERSION], use_bin_type=True)
    skip = len(msgpack.packb([0] * len(template))) - len(template)
    layout = _WIRE[cls] = _WireLayout(template, header + constant[1:], skip)
    return layout


def _map_size(payload: bytes | bytearray | memoryview) -> int | None:
    """Entries declared by a msgpack map header at the start of ``payload`` (None: not a map)."""
    if not payload:
        return None
    b0 = payload[0]
    if 0x80 <= b0 <= 0x8F:
        return b0 & 0x0F
    if b0 == 0xDE and len(payload) >= 3:
        return int.from_bytes(payload[1:3], "big")
    if b0 == 0xDF and len(payload) >= 5:
        return int.from_bytes(payload[1:5], "big")
    return None


def _not_a_map(payload: bytes | bytearray | memoryview) -> str:
    if not payload:
        return "not valid msgpack: empty payload"
    b0 = payload[0]
    if b0 == 0xC1:
        return "not valid msgpack: first byte 0xc1 is never used"
    if 0x90 <= b0 <= 0x9F or b0 in (0xDC, 0xDD):
        kind = "an array"
    elif 0xA0 <= b0 <= 0xBF or b0 in (0xD9, 0xDA, 0xDB):
        kind = "a string"
    elif b0 in (0xC4, 0xC5, 0xC6):
        kind = "binary data"
    elif b0 in (0xDE, 0xDF):
        kind = "a truncated map header"
    else:
        kind = f"a scalar or extension (first byte 0x{b0:02x})"
    return f"expected a msgpack map, got {kind}"


def _unpack_reason(exc: BaseException, limits: WireLimits) -> str:
    text = str(exc)
    if "max_bin_len" in text:
        return "binary (msgpack bin) values or keys are not allowed"
    if "max_ext_len" in text:
        return "msgpack extension types (e.g. timestamps) are not allowed"
    if "max_array_len" in text:
        return f"a list is longer than the limit of {limits.max_array_len} entries"
    if "max_str_len" in text:
        return f"a string is longer than the limit of {limits.max_str_bytes} bytes"
    if "max_map_len" in text:
        return f"a map has more than {limits.max_map_len} entries"
    if "not allowed for map key" in text:
        return "map keys must be strings"
    if isinstance(exc, UnicodeDecodeError):
        return "a string is not valid UTF-8"
    if isinstance(exc, msgpack.StackError):
        return "nested too deeply"
    if isinstance(exc, msgpack.ExtraData):
        return "trailing bytes after the message"
    return f"not valid msgpack: {type(exc).__name__}: {text[:120]}"


def _check_list_caps(name: str, body: dict[str, Any], caps_by_field: Any) -> None:
    for fname, caps in caps_by_field.items():
        value = body.get(fname)
        if isinstance(value, (list, tuple)):
            if len(value) > caps[0]:
                raise ProtocolError(name, fname, f"{len(value)} entries exceed the limit of {caps[0]}")
            if len(caps) > 1:
                for i, row in enumerate(value):
                    if isinstance(row, (list, tuple)) and len(row) > caps[1]:
                        raise ProtocolError(name, f"{fname}[{i}]", f"{len(row)} entries exceed the limit of {caps[1]}")


def _check_time(name: str, body: dict[str, Any], limits: WireLimits) -> None:
    """The header's tick inside the run's window, and sim_time_s = tick * tick_s."""
    tick = body.get("tick")
    if type(tick) is not int:
        return      # the field check names the type error
    first, last = limits.tick_range
    if not first <= tick <= last:
        raise ProtocolError(name, "tick", f"{tick} is outside this run's ticks {first}..{last}")
    step = limits.tick_s
    if step is not None:
        t_s = body.get("sim_time_s")
        if type(t_s) is int and t_s != tick * step:
            raise ProtocolError(name, "sim_time_s", f"{t_s} != tick * {step} ({tick * step})")


def _check_limits(name: str, body: dict[str, Any], limits: WireLimits, n_bytes: int) -> None:
    """Size, list lengths and the tick window: cheap checks done before any element check."""
    tl = limits.for_type(name)
    if n_bytes > tl.max_payload_bytes:
        raise ProtocolError(name, "<message>", _too_large(n_bytes, tl.max_payload_bytes))
    if tl.list_caps:
        _check_list_caps(name, body, tl.list_caps)
    _check_time(name, body, limits)


def _too_large(n_bytes: int, cap: int) -> str:
    return f"{n_bytes} bytes exceed the limit of {cap} bytes for this message type"


@dataclass(frozen=True)
class _Plan:
    """Everything decode needs to know about one message class, looked up once."""

    hints: dict[str, Any]
    field_names: tuple[str, ...]
    checkers: tuple[tuple[str, Checker], ...]
    n_keys: int
    known: frozenset[str]
    has_check: bool
    #: build instances from the validated values directly: what the generated ``__init__`` of a
    #: frozen dataclass without ``__post_init__`` does, without its per-field ``object.__setattr__``
    direct_init: bool
    #: the field values of a message, as a tuple in definition order
    getter: typing.Callable[[Any], tuple[Any, ...]]
    #: per field, the encoder's quick pre-test (``_quick``)
    quick: tuple[Quick, ...]
    #: the keys of the wire map: "schema", "schema_version", then the fields
    wire_keys: tuple[str, ...]
    #: every field's quick test at once, on the tuple of field values (``_class_quick``)
    quick_all: typing.Callable[[tuple[Any, ...]], bool]
    #: decode's quick test on a body: the converted field values, or None (``_decode_quick``)
    decode_quick: typing.Callable[[dict[Any, Any]], tuple[Any, ...] | None]


_PLANS: dict[type[Any], _Plan] = {}   # a cache, filled on first use of each class


def _plan(cls: type[Any]) -> _Plan:
    plan = _PLANS.get(cls)
    if plan is None:
        fields = dataclasses.fields(cls)
        hints = typing.get_type_hints(cls)
        names = tuple(f.name for f in fields)
        checkers = tuple((f.name, _compile(cls.SCHEMA_NAME, hints[f.name], dict(f.metadata))) for f in fields)
        direct = not hasattr(cls, "__post_init__") and "__slots__" not in cls.__dict__ and all(f.init for f in fields)
        quick = tuple(_quick(hints[f.name], _bounded(dict(f.metadata), hints[f.name])) for f in fields)
        quick_all = _class_quick(cls.SCHEMA_NAME, hints, fields, quick)
        plan = _PLANS[cls] = _Plan(hints, names, checkers, len(names) + 2,
                                   frozenset((*names, "schema", "schema_version")),
                                   callable(getattr(cls, "check", None)), direct, _values_getter(names), quick,
                                   ("schema", "schema_version", *names), quick_all,
                                   _decode_quick(cls.SCHEMA_NAME, hints, fields))
    return plan


def _values_getter(names: tuple[str, ...]) -> typing.Callable[[Any], tuple[Any, ...]]:
    if len(names) == 1:
        only = names[0]
        return lambda msg: (getattr(msg, only),)
    return operator.attrgetter(*names)


def decode(payload: bytes | bytearray | memoryview, expected: type[T] | None = None, *,
           limits: WireLimits = GENERIC) -> T:
    """Decode and validate msgpack bytes into a message object; anything else is ProtocolError.

    ``expected``: the type the topic carries; a message of another schema is rejected.
    ``limits``: the run's wire limits (``thermalsim.protocols.limits``), checked before any
    element is looked at: payload size, list and string lengths, no binary or extension
    values, map keys str only and unique, the tick window. The default, ``GENERIC``, bounds
    only what no run needs.
    """
    tl: TypeLimits | None
    if expected is not None:
        label: str = getattr(expected, "SCHEMA_NAME")
        tl = limits.for_type(label)
        cap = tl.max_payload_bytes
    else:
        label, tl, cap = "<unknown>", None, limits.max_payload_bytes
    n_bytes = len(payload)
    if n_bytes > cap:
        raise ProtocolError(label, "<message>", _too_large(n_bytes, cap))
    b0 = payload[0] if n_bytes else 0
    declared = b0 & 0x0F if 0x80 <= b0 <= 0x8F else _map_size(payload)    # fixmap: every message today
    if declared is None:
        raise ProtocolError(label, "<message>", _not_a_map(payload))
    try:
        body = limits.unpackb(payload)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError(label, "<message>", _unpack_reason(exc, limits)) from None
    if type(body) is not dict or len(body) != declared:
        raise ProtocolError(label, "<message>", "a map key appears more than once")
    raw_name = body.get("schema")
    cls = _REGISTRY.get(raw_name) if type(raw_name) is str else None
    if cls is None:
        raise ProtocolError(label, "schema", f"unknown schema {_brief(raw_name)}")
    name: str = cls.SCHEMA_NAME
    if expected is not None and cls is not expected:
        raise ProtocolError(label, "schema", f"this topic carries {label}, got {name}")
    if tl is None:
        tl = limits.for_type(name)
        if n_bytes > tl.max_payload_bytes:
            raise ProtocolError(name, "<message>", _too_large(n_bytes, tl.max_payload_bytes))
    version = body.get("schema_version")
    if type(version) is not int or version != cls.SCHEMA_VERSION:
        if type(version) is not int:
            raise ProtocolError(name, "schema_version", f"expected int, got {_brief(version)}")
        raise ProtocolError(name, "schema_version", f"version {version} is not supported (ours: {cls.SCHEMA_VERSION})")
    plan = _PLANS.get(cls) or _plan(cls)
    if len(body) != plan.n_keys:
        _reject_keys(name, body, plan.known)
    if tl.list_caps:
        _check_list_caps(name, body, tl.list_caps)
    _check_time(name, body, limits)
    values = plan.decode_quick(body)
    kwargs: dict[str, Any]
    if values is not None:                  # the common valid message: one generated test
        kwargs = dict(zip(plan.field_names, values))
    else:                                   # any doubt: the checkers, which name the bad field
        kwargs = _checked_fields(name, plan, body)
    msg: Any
    if plan.direct_init:
        msg = object.__new__(cls)
        msg.__dict__.update(kwargs)
    else:
        msg = cls(**kwargs)
    if plan.has_check:
        msg.check()
    return msg


def _checked_fields(name: str, plan: _Plan, body: dict[Any, Any]) -> dict[str, Any]:
    """Every field through its explicit checker, in definition order: the first bad or
    missing field is the ProtocolError."""
    kwargs: dict[str, Any] = {}
    fname = ""
    try:
        for fname, check in plan.checkers:
            kwargs[fname] = check(fname, body[fname])
    except KeyError:
        raise ProtocolError(name, fname, "required field is missing") from None
    return kwargs


def _reject_keys(name: str, body: dict[Any, Any], known: frozenset[str]) -> None:
    """The map has other keys than the schema's: name a non-string or unknown key."""
    for key in body:
        if type(key) is not str:
            raise ProtocolError(name, "<message>", f"map key {_brief(key)} is not a string")
    unknown = sorted(k for k in body if k not in known)
    if unknown:
        raise ProtocolError(name, unknown[0][:80], "unknown field")


def _json_type(tp: Any, meta: dict[str, Any]) -> dict[str, Any]:
    origin = typing.get_origin(tp)
    if origin is tuple:
        (inner, _e) = typing.get_args(tp)
        return {"type": "array", "items": _json_type(inner, meta)}
    out: dict[str, Any] = {"type": {int: "integer", float: "number", str: "string", bool: "boolean"}[tp]}
    if "minimum" in meta:
        out["minimum"] = meta["minimum"]
    if "maximum" in meta:
        out["maximum"] = meta["maximum"]
    if "choices" in meta:
        out["enum"] = list(meta["choices"])
    return out


def json_schema(cls: type[Any]) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a message type, as stored in the MCAP schema records."""
    props: dict[str, Any] = {
        "schema": {"const": cls.SCHEMA_NAME},
        "schema_version": {"const": cls.SCHEMA_VERSION},
    }
    for f in dataclasses.fields(cls):
        meta = dict(f.metadata)
        prop = _json_type(_hints(cls)[f.name], meta)
        desc = meta.get("description", "")
        if meta.get("unit"):
            desc = f"{desc} [{meta['unit']}]".strip()
        if desc:
            prop["description"] = desc
        props[f.name] = prop
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"thermalsim/{cls.SCHEMA_NAME}/v{cls.SCHEMA_VERSION}",
        "title": cls.SCHEMA_NAME,
        "description": (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else "",
        "type": "object",
        "properties": props,
        "required": ["schema", "schema_version", *[f.name for f in dataclasses.fields(cls)]],
        "additionalProperties": False,
    }
