"""Write tests/mpc/ipopt_reference.json: best-of-starts IPOPT objective for every instance file.

Usage: python benchmarks/mpc_harness/make_ipopt_reference.py   (about 1-2 min per instance on this machine)
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mpc_harness import INSTANCE_DIR, IPOPT_REFERENCE, load_instance  # noqa: E402
from mpc_harness.reference import best_of_starts  # noqa: E402

OUT = IPOPT_REFERENCE


def main() -> None:
    out = json.loads(OUT.read_text(encoding="utf-8")) if OUT.exists() else {}
    for f in sorted(INSTANCE_DIR.glob("*.json")):
        if f.stem in out:
            continue
        pb, warm = load_instance(f.stem)
        t0 = time.perf_counter()
        res = best_of_starts(pb, warm)
        out[f.stem] = {"best_objective": res[0].evaluation.objective, "best_start": res[0].start,
                       "best_violation": res[0].evaluation.max_violation,
                       "starts": {r.start: r.evaluation.objective for r in res}}
        print(f.stem, round(res[0].evaluation.objective, 4), res[0].start, f"{time.perf_counter() - t0:.0f} s", flush=True)
        OUT.write_text(json.dumps(out, indent=1, sort_keys=True), encoding="utf-8")


if __name__ == "__main__":
    main()
