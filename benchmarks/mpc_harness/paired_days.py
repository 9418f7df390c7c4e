"""Paired whole-process runs of ``bench_mpc_days.py``: A and B alternate (A B A B ...), each a fresh
process, so both see the same drift of a shared machine's load; per pair the CPU ratio B / A.

    python benchmarks/mpc_harness/paired_days.py [--pairs 3] [--days 2016-01-12,2016-01-15]
        [--controllers mpc-ns,mpc-sa] [--a-options 'NAME = VALUE;...'] [--b-options '...']
        [--a-tree DIR] [--b-tree DIR]

A tree is a checkout whose ``benchmarks/bench_mpc_days.py`` runs with this interpreter and that
tree's package first on ``sys.path`` (``--a-tree /path/to/main`` compares a branch against main).
Figures per process: the whole process's CPU (user + system, from ``getrusage`` of the child:
interpreter start, imports, the days, the recording reads and KPIs), the days' counted CPU (the sum
of bench_mpc_days' "CPU s", the in-process runs alone) and the MPC's (sum of "MPC CPU s"); the
energies of the days are printed once per side so that a result-changing B shows its effect.
The machine may be shared: the ratios of alternating pairs are the figure, not the absolute times.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[2]


def one(tree: Path, days: str, controllers: str, options: str) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = Path(f.name)
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(tree / "benchmarks" / "bench_mpc_days.py"), "--days", days, "--controllers", controllers,
           "--json-out", str(out)] + (["--options", options] if options else [])
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    rows = json.loads(out.read_text())["rows"]
    out.unlink()
    return dict(process=(after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
                days=sum(r["cpu_s"] for r in rows), mpc=sum(r["mpc_cpu_s"] for r in rows),
                energy={f"{r['date']} {r['controller']}": r["energy_kwh"] for r in rows},
                lps={f"{r['date']} {r['controller']}": r["lps_per_decision"] for r in rows})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--days", default="2016-01-12,2016-01-15")
    ap.add_argument("--controllers", default="mpc-ns,mpc-sa")
    ap.add_argument("--a-options", default="")
    ap.add_argument("--b-options", default="")
    ap.add_argument("--a-tree", default=str(HERE))
    ap.add_argument("--b-tree", default=str(HERE))
    args = ap.parse_args()
    a_tree, b_tree = Path(args.a_tree).resolve(), Path(args.b_tree).resolve()
    print(f"A: {a_tree} {args.a_options or '(defaults)'}\nB: {b_tree} {args.b_options or '(defaults)'}\n"
          f"days {args.days}, controllers {args.controllers}; load at start {os.getloadavg()[0]:.1f} (shared machine)")
    ratios: dict[str, list[float]] = {"process": [], "days": [], "mpc": []}
    first = {}
    for k in range(args.pairs):
        a = one(a_tree, args.days, args.controllers, args.a_options)
        b = one(b_tree, args.days, args.controllers, args.b_options)
        first = first or {"A": a, "B": b}
        for key in ratios:
            ratios[key].append(b[key] / a[key])
        print(f"pair {k + 1}: process CPU A {a['process']:.2f} s B {b['process']:.2f} s; days A {a['days']:.2f} "
              f"B {b['days']:.2f} s; MPC A {a['mpc']:.2f} B {b['mpc']:.2f} s; load {os.getloadavg()[0]:.1f}", flush=True)
    for key, r in ratios.items():
        print(f"ratio B/A {key:<8}: median {np.median(r):.3f} (min {min(r):.3f}, max {max(r):.3f})")
    for day in first["A"]["energy"]:
        ea, eb = first["A"]["energy"][day], first["B"]["energy"][day]
        print(f"{day}: energy A {ea:.9f} B {eb:.9f} kWh ({100 * (eb - ea) / ea:+.4f} %); LPs/decision "
              f"A {first['A']['lps'][day]:.2f} B {first['B']['lps'][day]:.2f}")


if __name__ == "__main__":
    main()
