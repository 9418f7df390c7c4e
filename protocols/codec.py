"""Validating msgpack codec and JSON Schemas, driven by the message dataclasses' field metadata.

A message type is a frozen dataclass with ``SCHEMA_NAME`` and ``SCHEMA_VERSION`` class
attributes; each field may carry metadata ``unit``, ``minimum``, ``maximum``, ``description``,
``choices``. Supported field types: int, float, str, bool, tuple[T, ...] and
tuple[tuple[T, ...], ...] of int/float/str (lists on the wire).

On the wire a message is a msgpack map: ``{"schema": name, "schema_version": v, <fields>}``.
Decoding rejects (ProtocolError naming the schema and field) unknown or missing fields, wrong
types, NaN/inf, out-of-range values, a schema name other than the one the topic expects, and a
schema major version other than ours.
"""
from __future__ import annotations

import dataclasses
import math
import typing
from functools import lru_cache
from typing import Any, TypeVar

import msgpack

T = TypeVar("T")

_REGISTRY: dict[str, type] = {}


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


def message_types() -> dict[str, type]:
    return dict(_REGISTRY)


@lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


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
            raise ProtocolError(schema, path, f"must be one of {list(meta['choices'])}, got {value!r}")
        return value
    else:  # pragma: no cover - schema definition error
        raise TypeError(f"unsupported field type {kind}")
    lo, hi = meta.get("minimum"), meta.get("maximum")
    if lo is not None and value < lo:
        raise ProtocolError(schema, path, f"{value} is below the minimum {lo} {meta.get('unit', '')}".rstrip())
    if hi is not None and value > hi:
        raise ProtocolError(schema, path, f"{value} is above the maximum {hi} {meta.get('unit', '')}".rstrip())
    return value


def _check(schema: str, path: str, tp: Any, value: Any, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin is tuple:
        (inner, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ProtocolError(schema, path, f"expected a list, got {type(value).__name__}")
        return tuple(_check(schema, f"{path}[{i}]", inner, v, meta) for i, v in enumerate(value))
    return _check_scalar(schema, path, tp, value, meta)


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
        def check_int(path: str, v: Any) -> Any:
            if type(v) is int and (lo is None or v >= lo) and (hi is None or v <= hi):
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
    return _fast_scalar(schema, tp, meta)


@lru_cache(maxsize=None)
def _checkers(cls: type) -> tuple[tuple[str, Checker], ...]:
    hints = _hints(cls)
    return tuple((f.name, _compile(cls.SCHEMA_NAME, hints[f.name], dict(f.metadata))) for f in dataclasses.fields(cls))


@lru_cache(maxsize=None)
def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def validate(msg: Any) -> None:
    """Check a message object's field values (types, finiteness, ranges); raise ProtocolError."""
    for name, check in _checkers(type(msg)):
        check(name, getattr(msg, name))
    post = getattr(msg, "check", None)
    if post is not None:
        post()


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def encode(msg: Any) -> bytes:
    """Validate and encode a message to msgpack bytes (deterministic: fields in definition order)."""
    validate(msg)
    cls = type(msg)
    body: dict[str, Any] = {"schema": cls.SCHEMA_NAME, "schema_version": cls.SCHEMA_VERSION}
    for name in _field_names(cls):
        body[name] = getattr(msg, name)      # msgpack packs tuples as arrays: the same bytes as lists
    return msgpack.packb(body, use_bin_type=True)


def decode(payload: bytes, expected: type[T] | None = None) -> T:
    """Decode and validate msgpack bytes into a message object.

    ``expected``: the type the topic carries; a message of another schema is rejected.
    """
    label = expected.SCHEMA_NAME if expected is not None else "<unknown>"
    try:
        body = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError(label, "<message>", f"not valid msgpack: {exc}") from None
    if not isinstance(body, dict):
        raise ProtocolError(label, "<message>", f"expected a msgpack map, got {type(body).__name__}")
    name = body.get("schema")
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ProtocolError(label, "schema", f"unknown schema {name!r}")
    cls = _REGISTRY[name]
    if expected is not None and cls is not expected:
        raise ProtocolError(label, "schema", f"this topic carries {expected.SCHEMA_NAME}, got {name}")
    version = body.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ProtocolError(name, "schema_version", f"expected int, got {version!r}")
    if version != cls.SCHEMA_VERSION:
        raise ProtocolError(name, "schema_version", f"version {version} is not supported (ours: {cls.SCHEMA_VERSION})")
    if len(body) != len(_field_names(cls)) + 2:
        unknown = sorted(set(body) - set(_field_names(cls)) - {"schema", "schema_version"})
        if unknown:
            raise ProtocolError(name, unknown[0], "unknown field")
    kwargs: dict[str, Any] = {}
    for fname, check in _checkers(cls):
        if fname not in body:
            raise ProtocolError(name, fname, "required field is missing")
        kwargs[fname] = check(fname, body[fname])
    msg = cls(**kwargs)
    post = getattr(msg, "check", None)
    if post is not None:
        post()
    return msg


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


def json_schema(cls: type) -> dict[str, Any]:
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
