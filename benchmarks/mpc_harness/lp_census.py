"""Where a recorded day's simplex iterations go: per LP kind of a decision, and per column block
the basis changes between each LP's start basis and its optimal basis.

    python benchmarks/mpc_harness/lp_census.py DIR [--scp NAME=VALUE ...] [--blocks] [--soc]

DIR holds every decision of one day (``make_instances.py --every 1``); the decisions are solved in
order as the controller solves them (``replay_day.replay``). Every LP is labelled by its place in
the decision: "polish-start" (the fixed-flow LP at the start point), "tr-first" (the first
trust-region LP), "tr-later" (trust-region LPs after the first, at a new iterate), "tr-bounds" (a
trust-region LP re-solved at the same iterate after a rejected step: only bounds change), "soc"
(the second-order correction's fixed-flow LP), "polish-final". Per kind: LPs, simplex iterations
(total and per decision) and HiGHS run CPU.

``--soc``: what each second-order correction changed (the outcome of its step with and without it:
turned a rejection into an acceptance, gave a better accepted point, improved a step rejected anyway,
or improved nothing), from the solver's trace ("soc" entries: the ratio before and after).

``--blocks``: HiGHS's start basis and optimal basis of every LP are read (a diagnostic that costs
~1 ms per LP) and, per column block of ``lp.LpLayout`` (T, H, V, u, m, qh, qc, S, w, slacks) and
for the rows as a whole, the number of variables whose basic status changed (entered or left
the basis) is summed per LP kind. A simplex iteration moves one variable into and one out of the
basis, so these counts show which columns the iterations are spent on (a variable that enters and
leaves again is not seen).
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mpc_harness.replay_day import load_day, parse_options  # noqa: E402

from thermalsim.control.mpc.controller import shift_plan  # noqa: E402
from thermalsim.control.mpc.scp import ScpSolver  # noqa: E402


def _basic_mask(basis: object, n_cols: int, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    col = np.array([int(s) for s in basis.col_status], dtype=np.int64)  # type: ignore[attr-defined]
    row = np.array([int(s) for s in basis.row_status], dtype=np.int64)  # type: ignore[attr-defined]
    return col[:n_cols] == 1, row[:n_rows] == 1


def census(problems: list, options: list[str], blocks: bool,
           soc: Counter | None = None) -> tuple[dict, dict, int]:
    """Solve ``problems`` (one day's decisions, in order) and count per LP kind: (kind -> [LPs, simplex
    iterations, CPU s of the LP solves], kind -> column block or "rows" -> basic-status changes, decisions).
    ``soc``: if given, the outcome of every second-order correction is counted into it (``soc_outcome``)."""
    opt = parse_options(options)
    total_simplex = 0
    solver: ScpSolver | None = None
    res = None
    per_kind: dict[str, list[float]] = defaultdict(lambda: [0, 0, 0.0])     # LPs, simplex it, run CPU s
    moves: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for pb in problems:
        if solver is None or not solver.matches(pb):
            solver = ScpSolver(pb, opt)
            res = None
            lay = solver.layout
            block_of = np.empty(lay.n_cols, dtype=object)
            for name, idx in lay.cols.items():
                block_of[idx.ravel()] = name
            original = solver._solve_lp
            log: list[tuple[int, float, dict[str, int]]] = []

            def traced(hs, lp, row_keep, x, basis, *, bounds_only=False, keep_duals=False, repaired=False,  # noqa: ANN001
                       _orig=original, _log=log, _lay=lay, _block_of=block_of):
                before = None
                if blocks:
                    if bounds_only or basis is None:
                        before = None if basis is None else hs.getBasis()
                    elif isinstance(basis, tuple):
                        before = (basis[0] == 1, basis[1] == 1)
                    else:
                        before = _basic_mask(basis, _lay.n_cols, _lay.n_rows)
                    if bounds_only:
                        before = _basic_mask(hs.getBasis(), _lay.n_cols, _lay.n_rows)
                c0 = time.process_time()
                out = _orig(hs, lp, row_keep, x, basis, bounds_only=bounds_only, keep_duals=keep_duals, repaired=repaired)
                cpu = time.process_time() - c0
                changed: dict[str, int] = {}
                if blocks and before is not None and out[0].ok and row_keep.all():
                    after = _basic_mask(hs.getBasis(), _lay.n_cols, _lay.n_rows)
                    diff = before[0] != after[0]
                    for name in _lay.cols:
                        changed[name] = int(np.count_nonzero(diff[_lay.cols[name].ravel()]))
                    changed["rows"] = int(np.count_nonzero(before[1] != after[1]))
                _log.append((out[0].simplex_iterations, cpu, changed))
                return out

            solver._solve_lp = traced  # type: ignore[method-assign]
        solver.trace = []
        log.clear()
        warm = shift_plan(res.plan) if res is not None else None
        res = solver.solve(pb, warm, res.lp_points if res is not None else None)
        total_simplex += res.simplex_iterations
        kinds = _label(solver.trace)
        if soc is not None:
            soc.update(soc_outcome(e[1], e[2], solver.opt.accept_ratio) for e in solver.trace if e[0] == "soc")
        for kind, (its, cpu, changed) in zip(kinds, log):
            per_kind[kind][0] += 1
            per_kind[kind][1] += its
            per_kind[kind][2] += cpu
            for name, n in changed.items():
                moves[kind][name] += n
    assert sum(v[1] for v in per_kind.values()) == total_simplex     # every LP of every decision labelled
    return dict(per_kind), {k: dict(v) for k, v in moves.items()}, len(problems)


def report(per_kind: dict, moves: dict, n_dec: int, blocks: bool) -> None:
    total = sum(v[1] for v in per_kind.values())
    print(f"{'LP kind':<14}{'LPs/dec':>8}{'simplex/dec':>12}{'it/LP':>8}{'share':>7}{'LP CPU ms/dec':>15}")
    for kind in ("polish-start", "tr-first", "tr-later", "tr-bounds", "soc", "polish-final"):
        if kind not in per_kind:
            continue
        n, its, cpu = per_kind[kind]
        print(f"{kind:<14}{n / n_dec:8.2f}{its / n_dec:12.1f}{its / max(n, 1):8.1f}{its / max(total, 1):7.0%}"
              f"{cpu * 1e3 / n_dec:15.2f}")
    print(f"{'all':<14}{sum(v[0] for v in per_kind.values()) / n_dec:8.2f}{total / n_dec:12.1f}")
    if blocks:
        names = sorted({k for m in moves.values() for k in m}, key=lambda s: (s == "rows", s))
        print("basic-status changes start -> optimal basis, per decision (columns by block; rows all together)")
        print(f"{'LP kind':<14}" + "".join(f"{n:>7}" for n in names))
        for kind in ("polish-start", "tr-first", "tr-later", "tr-bounds", "soc", "polish-final"):
            if kind in moves:
                print(f"{kind:<14}" + "".join(f"{moves[kind].get(n, 0) / n_dec:7.1f}" for n in names))


def soc_outcome(ratio_before: float, ratio_after: float, accept_ratio: float) -> str:
    """What a second-order correction changed, from the step's ratio without and with it."""
    accepted_before, accepted = ratio_before >= accept_ratio, ratio_after >= accept_ratio
    if ratio_after == ratio_before:
        return "no improvement, step " + ("accepted" if accepted else "rejected")
    if accepted and not accepted_before:
        return "rejection turned into an acceptance"
    return "better accepted point" if accepted else "improved, step rejected anyway"


def _label(trace: list[tuple]) -> list[str]:
    """The kind of every LP of one decision (module docstring), from ``ScpSolver.trace``: a fixed-flow
    LP followed by a step's "ratio" entry before the next LP is the second-order correction."""
    out = []
    seen_tr = False
    for i, e in enumerate(trace):
        if not isinstance(e[0], int):
            continue
        kind = e[1]
        if kind == "polish":
            nxt = trace[i + 1] if i + 1 < len(trace) else None
            if not seen_tr:
                out.append("polish-start")
            elif nxt is not None and nxt[0] in ("ratio", "soc"):
                out.append("soc")
            else:
                out.append("polish-final")
        elif kind == "tr-bounds":
            out.append("tr-bounds")
        else:
            out.append("tr-later" if seen_tr else "tr-first")
            seen_tr = True
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--scp", nargs="*", default=[])
    ap.add_argument("--blocks", action="store_true", help="basis changes per column block (slower)")
    ap.add_argument("--soc", action="store_true", help="what the second-order corrections changed")
    args = ap.parse_args()
    outcomes: Counter = Counter()
    per_kind, moves, n_dec = census(load_day(Path(args.folder)), args.scp, args.blocks, outcomes if args.soc else None)
    print(f"{n_dec} decisions from {args.folder}; options {args.scp or 'defaults'}")
    report(per_kind, moves, n_dec, args.blocks)
    if args.soc:
        print(f"second-order corrections: {sum(outcomes.values())} ({sum(outcomes.values()) / n_dec:.2f} per decision)")
        for outcome, n in outcomes.most_common():
            print(f"  {outcome:<40}{n:5d}")


if __name__ == "__main__":
    main()
