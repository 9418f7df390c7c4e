"""Seeded hostile payloads for the codec: the fuzz test and benchmarks/bench_codec_fuzz.py.

Kinds of case, drawn in fixed proportions from one ``random.Random(seed)``:

* ``valid``      a valid message of a random type (it must decode to itself)
* ``bytes``      bit flips, inserted, deleted or duplicated bytes, truncation of a valid message
* ``field``      one field's value replaced by a hostile value (deep nesting, huge ints, NaN,
                 bytes, maps, extension types, over-long lists and strings, wrong types)
* ``keys``       extra keys: bytes, empty bytes, int, duplicate, unknown; a missing key
* ``header``     schema name or version replaced; tick and sim_time_s huge or negative
* ``raw-length`` a field whose msgpack header claims 2**32 - 1 entries or bytes
* ``nesting``    a whole payload nested 10..100 000 deep (arrays or maps)
* ``random``     random bytes, 0..4096 long
* ``oversize``   a well-formed message far larger than its type's limit
"""
from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass
from typing import Any, Iterator

import msgpack

from wire_samples import PAPER_SHAPE, sample_message

from thermalsim.protocols.codec import encode, message_types
from thermalsim.protocols.limits import RunShape

KINDS = ("valid", "bytes", "field", "keys", "header", "raw-length", "nesting", "random", "oversize")
WEIGHTS = (10, 25, 25, 10, 10, 5, 5, 8, 2)


@dataclass(frozen=True)
class FuzzCase:
    kind: str
    expected: type            # the type the topic carries
    payload: bytes


def _deep(depth: int, as_map: bool) -> bytes:
    """A value nested ``depth`` deep, packed by hand (msgpack's packer stops at 512 levels)."""
    return (b"\x81\xa1a" if as_map else b"\x91") * depth + b"\x00"


def _hostile(rng: random.Random) -> bytes:
    """One hostile value, packed."""
    pick = rng.randrange(18)
    if pick == 0:
        return _deep(rng.choice((5, 100, 1000)), rng.random() < 0.5)
    if pick == 17:
        return b"\x93" + _deep(3, False) * 3
    return msgpack.packb(_hostile_object(rng, pick), use_bin_type=True)


def _hostile_object(rng: random.Random, pick: int) -> Any:
    if pick == 0:
        return [[[0]]]
    if pick == 1:
        return rng.choice((2**64 - 1, 2**63, -(2**63), 10**9, -1, 2**31))
    if pick == 2:
        return rng.choice((math.nan, math.inf, -math.inf, 1e308, -0.0))
    if pick == 3:
        return rng.randbytes(rng.randrange(0, 40))
    if pick == 4:
        return {"k": 1, "j": [1, 2]}
    if pick == 5:
        return msgpack.ExtType(rng.randrange(0, 128), b"\x00" * rng.randrange(0, 12))
    if pick == 6:
        return msgpack.Timestamp(rng.randrange(0, 2**32), 0)
    if pick == 7:
        return [rng.random() for _ in range(rng.choice((6, 200, 5000)))]
    if pick == 8:
        return "x" * rng.choice((100, 5000, 70000))
    if pick == 9:
        return None
    if pick == 10:
        return rng.random() < 0.5
    if pick == 11:
        return [[1] * rng.choice((2879, 2881, 3000))] * 5
    if pick == 12:
        return [None, "a", 1.5, [1]]
    if pick == 13:
        return rng.choice(("", "heater", "fan", "two-region-conserving", b"\xed\xb3\xbf"))
    if pick == 14:
        return [[0] * 2880] * rng.choice((4, 6))
    if pick == 15:
        return rng.uniform(-1e6, 1e6)
    return rng.randrange(-1000, 1000)


def _pack_map(items: list[tuple[Any, bytes]]) -> bytes:
    """A msgpack map from (key, already-packed value) pairs: lets a case carry raw headers."""
    n = len(items)
    head = bytes([0x80 | n]) if n < 16 else (b"\xde" + struct.pack(">H", n))
    return head + b"".join(msgpack.packb(k, use_bin_type=True) + v for k, v in items)


class _Seed:
    """A valid message, its bytes, its unpacked map and its (key, packed value) pairs, built once."""

    def __init__(self, msg: Any):
        self.msg = msg
        self.raw = encode(msg)
        self._body: dict[Any, Any] = msgpack.unpackb(self.raw, raw=False)
        self._items = [(k, msgpack.packb(v, use_bin_type=True)) for k, v in self._body.items()]

    def body(self) -> dict[Any, Any]:
        return dict(self._body)     # a shallow copy: cases replace top-level values only

    def items(self) -> list[tuple[Any, bytes]]:
        return list(self._items)


def _mutate_bytes(raw: bytes, rng: random.Random) -> bytes:
    data = bytearray(raw)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(5)
        if not data:
            break
        i = rng.randrange(len(data))
        if op == 0:
            data[i] ^= 1 << rng.randrange(8)
        elif op == 1:
            data[i] = rng.randrange(256)
        elif op == 2:
            data.insert(i, rng.randrange(256))
        elif op == 3:
            del data[i]
        else:
            data = data[:i]
    if rng.random() < 0.1:
        data += data[: rng.randrange(1, 8)]
    return bytes(data)


def fuzz_cases(seed: int, n: int, shape: RunShape = PAPER_SHAPE) -> Iterator[FuzzCase]:
    rng = random.Random(seed)
    types = [cls for _name, cls in sorted(message_types().items())]
    # a few valid messages per type, reused as mutation seeds (building them is the slow part)
    seeds = {cls: [_Seed(sample_message(cls, shape, random.Random(seed * 1000 + i))) for i in range(3)]
             for cls in types}
    oversize: dict[tuple[type, int], bytes] = {}
    for _ in range(n):
        kind = rng.choices(KINDS, WEIGHTS)[0]
        cls = rng.choice(types)
        j = rng.randrange(3)
        sd = seeds[cls][j]
        raw = sd.raw
        if kind == "valid":
            payload = raw
        elif kind == "bytes":
            payload = _mutate_bytes(raw, rng)
        elif kind == "field":
            items = sd.items()
            i = rng.choice(range(2, len(items)))
            items[i] = (items[i][0], _hostile(rng))
            payload = _pack_map(items)
        elif kind == "keys":
            body = sd.body()
            op = rng.randrange(5)
            if op == 0:
                body[b"extra"] = 1
                body["zzz"] = 2
            elif op == 1:
                body[b""] = 1
            elif op == 2:
                body[rng.choice((1, -5, 2.5))] = 1     # packb allows it; strict_map_key rejects
            elif op == 3:
                del body[rng.choice([k for k in body if k != "schema"])]
            else:
                items = sd.items()
                items.append(rng.choice(items))        # a key twice
                payload = _pack_map(items)
                yield FuzzCase(kind, cls, payload)
                continue
            payload = msgpack.packb(body, use_bin_type=True, strict_types=False)
        elif kind == "header":
            body = sd.body()
            op = rng.randrange(4)
            if op in (0, 1):
                items = sd.items()
                if op == 0 and rng.random() < 0.5:
                    value = msgpack.packb(rng.choice([c.SCHEMA_NAME for c in types]))
                else:
                    value = _hostile(rng)
                items[op] = (items[op][0], value)
                yield FuzzCase(kind, cls, _pack_map(items))
                continue
            if op == 2:
                t = rng.choice((10**9, 2**31, 2**63 - 1, -1, shape.n_ticks + 1))
                body["tick"], body["sim_time_s"] = t, min(t * 30, 2**64 - 1)
            else:
                body["sim_time_s"] = rng.choice((2**64 - 1, 10**11, -30, body["tick"] * 30 + 1))
            payload = msgpack.packb(body, use_bin_type=True)
        elif kind == "raw-length":
            items = sd.items()
            key = rng.choice(items)[0]
            header = rng.choice((b"\xdd\xff\xff\xff\xff", b"\xdb\xff\xff\xff\xff", b"\xdf\xff\xff\xff\xff",
                                 b"\xc6\xff\xff\xff\xff", b"\xc9\xff\xff\xff\xff\x01"))
            items = [(k, header + b"\x00" * rng.randrange(0, 16) if k == key else v) for k, v in items]
            payload = _pack_map(items)
        elif kind == "nesting":
            depth = rng.choice((10, 100, 1000, 5000, 100_000))
            unit = b"\x81\xa1a" if rng.random() < 0.5 else b"\x91"
            payload = unit * depth + b"\x00"
        elif kind == "random":
            payload = rng.randbytes(rng.randrange(0, 4097))
        else:
            key = (cls, j)
            if key not in oversize:
                oversize[key] = _oversize(sd.body())
            payload = oversize[key]
        yield FuzzCase(kind, cls, payload)


def _oversize(body: dict[Any, Any]) -> bytes:
    """A well-formed message whose lists (or, without lists, source) are far too long."""
    lists = [k for k, v in body.items() if isinstance(v, list)]
    if lists:
        body[lists[-1]] = [0.5] * 200_000
    else:
        body["source"] = "x" * 200_000
    return msgpack.packb(body, use_bin_type=True)
