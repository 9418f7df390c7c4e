"""Codec speed on valid messages: decode and encode per message type, in microseconds of CPU.

Each type's sample (the paper's shape: 5 rooms, 144-step horizon, 2880-sample day plan) is
decoded ``--number`` times; the best of ``--repeat`` rounds is printed beside plain
``msgpack.unpackb`` of the same bytes (the floor: what any validating decoder must pay), so the
ratio column does not depend on the machine's load. ``--baseline REF`` also loads
``protocols/codec.py`` as it was at git REF (e.g. ``main``) into this process and prints its
time and the ratio now / then on the same bytes.

    python benchmarks/bench_codec.py [--number 2000] [--repeat 5] [--baseline main] [--limits]

``--limits`` decodes with the run's wire limits (``limits_for(PAPER_SHAPE)``), as receivers do.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any, Callable

import msgpack

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from wire_samples import PAPER_SHAPE, samples_of_every_type  # noqa: E402

from thermalsim.protocols import codec  # noqa: E402
from thermalsim.protocols.limits import limits_for  # noqa: E402

HOT = ("thermalsim.RoomStates", "thermalsim.SpotCommand", "thermalsim.WeatherActual", "thermalsim.OccupancyActual",
       "thermalsim.AhuState", "thermalsim.Tick")


def cpu_us(fns: list[Callable[[], Any]], number: int, repeat: int) -> list[float]:
    """Best CPU microseconds per call of each function; the functions take turns in every
    round, so a change of machine load hits them alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            t0 = time.process_time()
            for _ in range(number):
                fn()
            best[i] = min(best[i], (time.process_time() - t0) / number * 1e6)
    return best


def load_baseline(ref: str) -> types.ModuleType | None:
    root = Path(__file__).resolve().parents[1]
    try:
        src = subprocess.run(["git", "-C", str(root), "show", f"{ref}:protocols/codec.py"], check=True,
                             capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"baseline {ref}: cannot read protocols/codec.py ({exc})", file=sys.stderr)
        return None
    mod = types.ModuleType("codec_baseline")
    sys.modules[mod.__name__] = mod                 # a dataclass in it looks its module up
    exec(compile(src, f"{ref}:protocols/codec.py", "exec"), mod.__dict__)
    mod._REGISTRY.update(codec.message_types())     # the same message classes, decoded by the old code
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--number", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", help="git ref whose protocols/codec.py is the baseline, e.g. main")
    ap.add_argument("--limits", action="store_true", help="decode with the paper run's wire limits")
    args = ap.parse_args()
    base = load_baseline(args.baseline) if args.baseline else None
    limits = limits_for(PAPER_SHAPE) if args.limits else None
    samples = samples_of_every_type()
    head = f"{'type':<28}{'bytes':>7}{'unpackb us':>12}{'decode us':>11}{'x unpackb':>10}{'encode us':>11}"
    if base:
        head += f"{'base dec us':>13}{'now/base':>10}"
    print(f"codec on valid messages, CPU time per call (best of {args.repeat} x {args.number});"
          f" limits: {'paper run' if limits else 'generic'}")
    print(head)
    hot_now = hot_base = 0.0
    for name, msg in samples.items():
        cls = type(msg)
        raw = codec.encode(msg)
        kw = {"limits": limits} if limits is not None else {}
        fns: list[Callable[[], Any]] = [lambda: msgpack.unpackb(raw, raw=False), lambda: codec.decode(raw, cls, **kw),
                                        lambda: codec.encode(msg)]
        if base:
            fns.append(lambda: base.decode(raw, cls))
        t_floor, t_dec, t_enc, *rest = cpu_us(fns, args.number, args.repeat)
        line = f"{name.split('.')[-1]:<28}{len(raw):>7}{t_floor:>12.2f}{t_dec:>11.2f}{t_dec / t_floor:>10.2f}{t_enc:>11.2f}"
        if base:
            t_base = rest[0]
            line += f"{t_base:>13.2f}{t_dec / t_base:>10.2f}"
            if name in HOT:
                hot_base += t_base
        if name in HOT:
            hot_now += t_dec
        print(line)
    print(f"per-tick hot set ({', '.join(n.split('.')[-1] for n in HOT)}): decode {hot_now:.2f} us"
          + (f", baseline {hot_base:.2f} us, now/base {hot_now / hot_base:.3f}" if base else ""))


if __name__ == "__main__":
    main()
