"""Benchmark: building the error matrix (normalised Hamming distances) of occupancy strings.

Prints, for 1 000 and 10 000 strings of 2880 samples, the build time and the peak memory
traced by ``tracemalloc`` (numpy allocations included) plus the process's peak RSS, and
the speed-up of the packed-popcount implementation over a naive numpy comparison of the
unpacked strings on a small pool.

The strings are GENERATED (Page et al. 2008 model, per-day profiles, calibrated on the
shipped UCI and Arup weekdays, half each), not real: there are only 26 real weekdays.

Usage::

    python benchmarks/bench_error_matrix.py [--sizes 1000 10000] [--naive-n 300] [--seed 1]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc

import numpy as np

from thermalsim.occupancy.datasets import load_arup, load_uci
from thermalsim.occupancy.error_matrix import HAS_BITWISE_COUNT, hamming_matrix
from thermalsim.occupancy.generator import fit_page_model
from thermalsim.occupancy.pool import select_days


def generated_strings(n: int, seed: int) -> np.ndarray:
    """``(n, 2880)`` generated strings, half UCI-calibrated, half Arup-calibrated."""
    out = []
    for k, loader in enumerate((load_uci, load_arup)):
        model = fit_page_model(select_days(loader(), min_occupied_fraction=1e-9).kept, mode="per_day")
        rng = np.random.default_rng([seed, k])
        m = n // 2 if k == 0 else n - n // 2
        out += [d.bits for d in model.generate(m, rng)]
    return np.stack(out)


def naive_matrix(bits: np.ndarray) -> np.ndarray:
    """Unpacked byte comparison, one row at a time (what one would write first)."""
    n = bits.shape[0]
    out = np.empty((n, n), dtype=np.float32)
    for i in range(n):
        out[i] = (bits[i][None, :] != bits).mean(axis=1)
    return out


def timed(fn, *args):
    tracemalloc.start()
    t0 = time.perf_counter()
    result = fn(*args)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return result, elapsed, peak


def main(sizes: list[int], naive_n: int, seed: int) -> int:
    print(f"numpy {np.__version__}; popcount: {'numpy.bitwise_count' if HAS_BITWISE_COUNT else '16-bit LUT'}")
    print("strings: GENERATED (Page 2008 per-day profiles, calibrated on UCI + Arup weekdays), L = 2880")
    bits = generated_strings(naive_n, seed)
    fast, t_fast, _ = timed(hamming_matrix, bits)
    slow, t_slow, _ = timed(naive_matrix, bits)
    assert np.allclose(fast, slow, atol=1e-6), "fast and naive matrices differ"
    print(f"n = {naive_n:>6}: naive {t_slow:8.3f} s, fast {t_fast:8.3f} s, ratio {t_slow / t_fast:6.1f}x "
          "(results equal)")
    for n in sizes:
        bits = generated_strings(n, seed)
        matrix, elapsed, peak = timed(hamming_matrix, bits)
        out_mb = matrix.nbytes / 2**20
        print(f"n = {n:>6}: build {elapsed:8.2f} s, traced peak {peak / 2**20:8.1f} MiB "
              f"(output {out_mb:.1f} MiB), mean distance {matrix.mean():.3f}")
        if n <= 2000:
            _, t_lut, _ = timed(lambda b: hamming_matrix(b, popcount="lut"), bits)
            print(f"n = {n:>6}: build {t_lut:8.2f} s with the numpy<2 fallback (16-bit LUT)")
        del matrix
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"process peak RSS {rss:.0f} MiB")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--naive-n", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    sys.exit(main(args.sizes, args.naive_n, args.seed))
