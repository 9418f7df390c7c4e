"""Seeded fuzz of the codec: any byte string gives a message or ProtocolError, and fast.

12,000 cases (tests/wire_fuzz.py: mutations of valid messages of every type, random bytes,
deep nesting, mixed and duplicate keys, huge declared lengths, wrong types, oversize
messages), each through two decoders: a receiver's (the topic's type, the paper run's wire
limits) and the generic one (no type, no run). benchmarks/bench_codec_fuzz.py runs 1 M.
"""
from __future__ import annotations

import collections
import time

from wire_fuzz import KINDS, fuzz_cases
from wire_samples import PAPER_SHAPE

from thermalsim.protocols import ProtocolError, decode, encode
from thermalsim.protocols.limits import GENERIC, limits_for

N_CASES = 12_000
#: per-case bounds in CPU seconds of this thread (wall time on a shared machine includes other
#: processes' turns), generous: the slowest case under a run's limits (a valid day plan) takes
#: ~2 ms, under the generic limits ~25 ms
MAX_S_RUN_LIMITS = 0.25
MAX_S_GENERIC = 1.0


def test_every_case_is_a_message_or_a_protocol_error() -> None:
    run = limits_for(PAPER_SHAPE)
    outcomes: collections.Counter[tuple[str, str]] = collections.Counter()
    slowest = {"run": 0.0, "generic": 0.0}
    n = 0
    for case in fuzz_cases(seed=20260110, n=N_CASES):
        n += 1
        for label, limits, expected in (("run", run, case.expected), ("generic", GENERIC, None)):
            t0 = time.thread_time()
            try:
                msg = decode(case.payload, expected, limits=limits)
            except ProtocolError as exc:
                outcomes[(case.kind, "rejected")] += 1
                assert len(str(exc)) < 600, f"{case.kind}: error message not bounded: {str(exc)[:200]}..."
            else:
                outcomes[(case.kind, "accepted")] += 1
                if expected is not None:
                    assert type(msg) is expected
                # whatever decode accepts is a complete, valid message: it encodes again, identically typed
                assert decode(encode(msg), type(msg), limits=limits) == msg
            dt = time.thread_time() - t0
            slowest[label] = max(slowest[label], dt)
            assert dt < (MAX_S_RUN_LIMITS if label == "run" else MAX_S_GENERIC), \
                f"{case.kind} case of {len(case.payload)} bytes took {dt:.3f} s CPU ({label} limits)"
    assert n == N_CASES
    # the corpus really exercises both outcomes: every hostile kind is rejected at least sometimes,
    # and every valid message is accepted
    for kind in KINDS:
        assert outcomes[(kind, "rejected")] + outcomes[(kind, "accepted")] > 0, f"no {kind} case drawn"
        if kind != "valid":
            assert outcomes[(kind, "rejected")] > 0, kind
    assert outcomes[("valid", "rejected")] == 0
    print(f"fuzz: {n} cases x 2 decoders; slowest {slowest}; {dict(outcomes)}")


def test_valid_cases_decode_to_themselves() -> None:
    run = limits_for(PAPER_SHAPE)
    seen = 0
    for case in fuzz_cases(seed=7, n=600):
        if case.kind == "valid":
            seen += 1
            msg = decode(case.payload, case.expected, limits=run)
            assert encode(msg) == case.payload
    assert seen > 20
