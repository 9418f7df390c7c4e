"""Fuzz the codec with 1 M seeded hostile payloads: decodes per second and the slowest case.

The cases are tests/wire_fuzz.py's (mutated valid messages of every type, random bytes, deep
nesting, mixed and duplicate keys, huge declared lengths, wrong types, oversize messages).
Each is decoded as a receiver of the paper run does (the topic's type, the run's wire limits)
and, with ``--generic``, also with no type and no run. Any outcome other than a message or a
ProtocolError is counted and the first few printed. Times are CPU seconds of this thread (wall beside the slowest).

    python benchmarks/bench_codec_fuzz.py [--cases 1000000] [--seed 1] [--generic] [--baseline main]

``--baseline REF`` runs the same cases through ``protocols/codec.py`` as it was at git REF and
counts what it raised besides ProtocolError (the failures issue 10 reported).
"""
from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_codec import load_baseline  # noqa: E402
from wire_fuzz import fuzz_cases  # noqa: E402
from wire_samples import PAPER_SHAPE  # noqa: E402

from thermalsim.protocols import ProtocolError, decode  # noqa: E402
from thermalsim.protocols.limits import GENERIC, limits_for  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--generic", action="store_true", help="also decode with no type and the generic limits")
    ap.add_argument("--baseline", help="git ref of the codec to compare crash counts with")
    args = ap.parse_args()
    run = limits_for(PAPER_SHAPE)
    decoders = [("receiver (type + run limits)", True, run)]
    if args.generic:
        decoders.append(("generic (no type, no run)", False, GENERIC))
    base = load_baseline(args.baseline) if args.baseline else None

    t_gen = 0.0
    cpu = {name: 0.0 for name, _, _ in decoders}
    slowest = {name: (0.0, 0.0, "", 0) for name, _, _ in decoders}   # CPU s, wall s, kind, bytes
    outcomes: collections.Counter[tuple[str, str]] = collections.Counter()
    escaped: collections.Counter[tuple[str, str]] = collections.Counter()
    base_escaped: collections.Counter[tuple[str, str]] = collections.Counter()
    examples: list[str] = []
    gen = fuzz_cases(args.seed, args.cases)
    n = 0
    while True:
        t0 = time.process_time()
        case = next(gen, None)
        t_gen += time.process_time() - t0
        if case is None:
            break
        n += 1
        for name, typed, limits in decoders:
            t0 = time.perf_counter()
            c0 = time.thread_time()
            try:
                decode(case.payload, case.expected if typed else None, limits=limits)
                outcomes[(case.kind, "message")] += 1
            except ProtocolError:
                outcomes[(case.kind, "ProtocolError")] += 1
            except Exception as exc:  # exactly what must never happen
                escaped[(case.kind, type(exc).__name__)] += 1
                if len(examples) < 5:
                    examples.append(f"{case.kind}: {type(exc).__name__}: {str(exc)[:120]}")
            dc = time.thread_time() - c0
            cpu[name] += dc
            if dc > slowest[name][0]:
                slowest[name] = (dc, time.perf_counter() - t0, case.kind, len(case.payload))
        if base is not None:
            try:
                base.decode(case.payload, case.expected)
            except base.ProtocolError:
                pass
            except ProtocolError:      # raised by the message classes' own checks: still a ProtocolError
                pass
            except Exception as exc:
                base_escaped[(case.kind, type(exc).__name__)] += 1
    print(f"codec fuzz: {n:,} cases (seed {args.seed}, generated in {t_gen:.1f} s CPU)")
    for name, _, _ in decoders:
        dc, dw, kind, size = slowest[name]
        print(f"  {name:<30} {n / cpu[name]:>10,.0f} decodes/s CPU ({cpu[name] / n * 1e6:.1f} us mean)   "
              f"slowest {dc * 1e3:.2f} ms CPU, {dw * 1e3:.2f} ms wall ({kind}, {size:,} bytes)")
    kinds = sorted({k for k, _ in outcomes})
    print("  outcomes per kind (all decoders): " + ", ".join(
        f"{k} {outcomes[(k, 'message')]}/{outcomes[(k, 'ProtocolError')]}" for k in kinds) + "  (message/ProtocolError)")
    print(f"  anything else raised: {sum(escaped.values())}" + (f" {dict(escaped)}" if escaped else ""))
    for line in examples:
        print(f"    {line}")
    if base is not None:
        print(f"  baseline {args.baseline}: raised besides ProtocolError: {sum(base_escaped.values())} "
              f"{dict(base_escaped)}")


if __name__ == "__main__":
    main()
