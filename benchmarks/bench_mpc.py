"""Time per MPC decision: the LP solver (default) against the previous solver, the LP solver of an
earlier commit (the second round of issue 8 by default) and do-mpc, on the same instances; room scaling.

Usage:  python benchmarks/bench_mpc.py [--instances DIR ...] [--no-dompc] [--no-previous]
                                       [--compare-commit REV | --no-compare] [--max-instances N]
                                       [--rooms 5 20 50] [--scaling-instances 10]
                                       [--scp NAME=VALUE ...]
                                       [--loop-days 2016-01-15,2016-07-15 | --no-loop]

* Instances: each DIR holds recorded decisions (problem + the warm start the controller used,
  the previous plan shifted, in meta["warm_plan"]); default: the 40 recorded instances of
  tests/mpc/instances. Closed-loop decision sets are recorded with
  ``benchmarks/mpc_harness/make_instances.py`` (real in-process runs). Instances without a warm
  start (the first decision of a day) start cold. A decision is ``solve(problem, warm)`` on a
  solver already built for the structure (build time reported apart); the LP solver gets no
  basis from outside (the previous decision's LP is not in the instance file), so its first LP
  starts from the warm plan's own point.
* Per decision: CPU (process time, HiGHS included) and wall time, LPs and simplex iterations.
  The machine may be shared: CPU is the primary figure.
* Previous solver: ``scp_solver = "legacy"`` (Pyomo persistent model, in-place coefficient
  updates), same instance, same warm start.
* do-mpc: ``mpc_harness.dompc.DoMpcReference`` (CasADi + IPOPT, the same problem; nominal comfort
  only). All plans are scored by the same evaluator (problem.evaluate on the true model).
* ``--scp NAME=VALUE``: the new solver with these ``ScpOptions`` fields (e.g. ``stop_on_reject=True``,
  ``block_after_steps=12``), to measure one option against the defaults of the same tree.
* Earlier commit (``--compare-commit``, default the second round of issue 8, 52b0fdb): its source
  tree is extracted with ``git archive`` into a temporary folder and the same instances are solved
  there by ``mpc_harness/solve_instances.py`` in a subprocess with that tree first on PYTHONPATH
  (same machine, same run, its own process), column "r2".
* Scaling (cold): --scaling-instances of the warm-started instances tiled to 5, 20, 50 rooms (zones
  of 5 equal-split rooms sharing one AHU: supply temperature, recirculation and the fan's power on
  the total flow couple them), each solved once from its own tiled warm start, without a previous
  decision's LP basis; CPU, LPs, simplex iterations and the objective (true model) per size
  (``--scaling-detail``: per instance). This is the issue's room-scaling figure.
* Scaling in the loop (``--loop-rooms``, default 20): every decision of the in-loop days below tiled
  to that size and solved in sequence with the previous tiled decision's plan and LP bases carried,
  as a 20-room building's controller would solve them (open loop: the states are the 5-room day's,
  tiled); labelled "in-loop", extra information beside the cold figure.
* In-loop decisions (``--loop-days``, NS and SA): every decision of those closed-loop days,
  recorded from a real in-process run of this tree (``mpc_harness/make_instances.py``), solved
  again IN SEQUENCE as the controller solves them: each warm-started from the previous decision's
  plan shifted and from its LP bases (``mpc_harness/replay_day.py``). These are the decisions a
  run makes; the instance set above is solved COLD (no previous basis), so its medians are those
  of isolated, mostly hard decisions. Both are printed, labelled. The earlier commit solves the
  same day's decisions in sequence too (``solve_instances.py --in-loop``).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mpc_harness import INSTANCE_DIR, REPO, load_instance, tiled, tiled_pair  # noqa: E402

from thermalsim.control.mpc.scp import ScpOptions, ScpSolver  # noqa: E402
from thermalsim.control.mpc.scp_legacy import ScpMpcSolver  # noqa: E402


class Timed:
    """CPU and wall seconds of a block."""

    def __enter__(self) -> "Timed":
        self.c0, self.w0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.cpu, self.wall = time.process_time() - self.c0, time.perf_counter() - self.w0


class SolverPool:
    """One solver per problem structure (as a run has one per structure)."""

    def __init__(self, make):
        self.make, self.solvers, self.build_s = make, [], 0.0

    def get(self, pb):
        for s in self.solvers:
            same = s.matches(pb) if hasattr(s, "matches") else (s.n, s.h, s.nc) == (pb.n_rooms, pb.horizon, pb.n_channels)
            if same:
                return s
        with Timed() as t:
            s = self.make(pb)
        self.build_s += t.wall
        self.solvers.append(s)
        return s


EARLIER_COMMIT = "52b0fdb"         # the second round of issue 8 (the first round: de96623)
NEW_OPTIONS = ScpOptions()


def new_solver(pb) -> ScpSolver:
    return ScpSolver(pb, NEW_OPTIONS)
WORKER = Path(__file__).resolve().parent / "mpc_harness" / "solve_instances.py"


class EarlierCommit:
    """The source tree of an earlier commit, extracted once (``git archive``), and its solver run on
    instance files in a subprocess (``mpc_harness/solve_instances.py``)."""

    def __init__(self, rev: str):
        self.rev = rev
        self._tmp = tempfile.TemporaryDirectory(prefix="thermalsim-compare-")
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", self._tmp.name], input=archive, check=True)

    def solve(self, files: list[Path], rooms: int = 0, in_loop: bool = False) -> dict[str, dict]:
        env = dict(os.environ, PYTHONPATH=self._tmp.name)
        cmd = ([sys.executable, str(WORKER), *map(str, files)] + (["--rooms", str(rooms)] if rooms else [])
               + (["--in-loop"] if in_loop else []))
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
        rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
        return {r["file"]: r for r in rows}


def stats(x: list[float]) -> str:
    a = np.asarray(x) * 1e3
    return f"median {np.median(a):8.1f} ms  p95 {np.percentile(a, 95):8.1f} ms"


def run_set(files: list[Path], previous: bool, dompc: bool, earlier: EarlierCommit | None) -> None:
    r1 = earlier.solve(files) if earlier is not None else {}
    new_pool = SolverPool(new_solver)
    old_pool = SolverPool(ScpMpcSolver)
    dm_pool = SolverPool(lambda pb: __import__("mpc_harness.dompc", fromlist=["DoMpcReference"]).DoMpcReference(pb))
    rows = []
    print(f"{'instance':40s} {'new CPU':>8s} {'wall':>7s} {'LP':>3s} {'splx':>5s} {'J new':>9s}"
          + (f" {'r2 CPU':>8s} {'wall':>7s} {'LP':>3s} {'splx':>5s} {'J r2':>9s}" if earlier else "")
          + (f" {'old CPU':>8s} {'wall':>7s} {'LP':>3s} {'splx':>5s} {'J old':>9s}" if previous else "")
          + (f" {'do-mpc':>8s} {'J do-mpc':>9s}" if dompc else ""))
    for f in files:
        pb, warm = load_instance(f)
        s = new_pool.get(pb)
        with Timed() as t:
            r = s.solve(pb, warm)
        row = dict(name=pb.name, cpu=t.cpu, wall=t.wall, lps=r.lp_solves, simplex=r.simplex_iterations,
                   J=r.evaluation.objective, status=r.status)
        line = f"{pb.name[:40]:40s} {t.cpu * 1e3:8.1f} {t.wall * 1e3:7.1f} {r.lp_solves:3d} {r.simplex_iterations:5d} {row['J']:9.3f}"
        e = r1.get(str(f))
        if e is not None:
            row.update(r1_cpu=e["cpu"], r1_wall=e["wall"], r1_lps=e["lps"], r1_simplex=e["simplex"], r1_J=e["J"])
            line += f" {e['cpu'] * 1e3:8.1f} {e['wall'] * 1e3:7.1f} {e['lps']:3d} {e['simplex']:5d} {e['J']:9.3f}"
        if previous:
            so = old_pool.get(pb)
            if not getattr(so, "_static_done", False):
                so.solve(pb, warm)                    # its first call syncs static data once per run
            with Timed() as t:
                ro = so.solve(pb, warm)
            row.update(old_cpu=t.cpu, old_wall=t.wall, old_lps=ro.lp_solves, old_simplex=ro.simplex_iterations,
                       old_J=ro.evaluation.objective)
            line += f" {t.cpu * 1e3:8.1f} {t.wall * 1e3:7.1f} {ro.lp_solves:3d} {ro.simplex_iterations:5d} {row['old_J']:9.3f}"
        if dompc:
            if pb.occupant_heat_comfort != "nominal":
                line += "  (do-mpc: nominal comfort only)"
            else:
                from mpc_harness.reference import standard_starts
                d = dm_pool.get(pb)
                with Timed() as t:
                    rd = d.solve(pb, warm if warm is not None else standard_starts(pb)["cold"])
                row.update(dm_cpu=t.cpu, dm_wall=t.wall, dm_J=rd.objective)
                line += f" {t.cpu * 1e3:8.1f} {rd.objective:9.3f}" + ("" if rd.success else " (not converged)")
        rows.append(row)
        print(line, flush=True)
    print(f"\n{len(rows)} cold instances (each solved alone, no previous decision's basis); solver build (once per structure): new {new_pool.build_s:.2f} s"
          + (f", previous {old_pool.build_s:.2f} s" if previous else "") + (f", do-mpc {dm_pool.build_s:.1f} s" if dompc else ""))
    print(f"  new (LP solver):     CPU {stats([r['cpu'] for r in rows])} | wall {stats([r['wall'] for r in rows])}"
          f" | LPs {np.mean([r['lps'] for r in rows]):5.2f}/decision, simplex it {np.mean([r['simplex'] for r in rows]):6.0f}/decision")
    e_rows = [r for r in rows if "r1_cpu" in r]
    if e_rows:
        print(f"  earlier ({earlier.rev}):   CPU {stats([r['r1_cpu'] for r in e_rows])} | wall "
              f"{stats([r['r1_wall'] for r in e_rows])} | LPs {np.mean([r['r1_lps'] for r in e_rows]):5.2f}/decision, "
              f"simplex it {np.mean([r['r1_simplex'] for r in e_rows]):6.0f}/decision")
        ratio = np.median([r["r1_cpu"] for r in e_rows]) / np.median([r["cpu"] for r in e_rows])
        dj = np.array([(r["J"] - r["r1_J"]) / max(abs(r["r1_J"]), 1e-3) for r in e_rows])
        print(f"  earlier / new: median CPU {ratio:.2f}x; objective new vs earlier: median {100 * np.median(dj):+.3f} %, "
              f"worst {100 * dj.max():+.2f} %, best {100 * dj.min():+.2f} %")
    if previous:
        print(f"  previous (legacy):   CPU {stats([r['old_cpu'] for r in rows])} | wall {stats([r['old_wall'] for r in rows])}"
              f" | LPs {np.mean([r['old_lps'] for r in rows]):5.2f}/decision, simplex it {np.mean([r['old_simplex'] for r in rows]):6.0f}/decision")
        ratio = np.median([r["old_cpu"] for r in rows]) / np.median([r["cpu"] for r in rows])
        dj = np.array([(r["J"] - r["old_J"]) / max(abs(r["old_J"]), 1e-3) for r in rows])
        print(f"  previous / new: median CPU {ratio:.1f}x; objective new vs previous: median {100 * np.median(dj):+.3f} %, "
              f"worst {100 * dj.max():+.2f} %, best {100 * dj.min():+.2f} %")
    dm = [r for r in rows if "dm_cpu" in r]
    if dm:
        print(f"  do-mpc (IPOPT):      CPU {stats([r['dm_cpu'] for r in dm])} | wall {stats([r['dm_wall'] for r in dm])}")
        dj = np.array([(r["J"] - r["dm_J"]) / max(abs(r["dm_J"]), 1e-3) for r in dm])
        print(f"  do-mpc / new: median CPU {np.median([r['dm_cpu'] for r in dm]) / np.median([r['cpu'] for r in dm]):.0f}x; "
              f"objective new within +-1 % of do-mpc on {int(np.sum(np.abs(dj) <= 0.01))}/{len(dm)}, better by > 1 % on "
              f"{int(np.sum(dj < -0.01))}, worse by > 1 % on {int(np.sum(dj > 0.01))}")


def run_loop_days(dates: list[str], controllers: list[str], earlier: EarlierCommit | None,
                  loop_rooms: list[int] | None = None) -> None:
    """Closed-loop decisions in sequence (module docstring): per day and controller, and all together; with
    ``loop_rooms``, every decision of those days also tiled to each size and solved in sequence (warm)."""
    from mpc_harness.make_instances import record_day
    from mpc_harness.replay_day import load_day, replay

    from bench_mpc_days import DAYS
    print("\n== in-loop decisions: every decision of the closed-loop days, solved in sequence with the previous "
          "decision's plan and LP bases carried (what a run does; the instances above are solved cold)")
    every: dict[str, list[dict]] = {"new": [], "earlier": []}
    tiled_rows: dict[int, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="thermalsim-loop-") as tmp:
        for season, date, weather in DAYS:
            if date not in dates:
                continue
            for ctrl in controllers:
                folder = Path(tmp) / f"{date}-{ctrl}"
                folder.mkdir()
                record_day(season, date, weather, ctrl, "", folder, 1)
                rows = replay(load_day(folder), NEW_OPTIONS)
                every["new"] += rows
                line = (f"  {date} {ctrl}: new CPU {stats([r['cpu_ms'] / 1e3 for r in rows])}"
                        f" | LPs {np.mean([r['lps'] for r in rows]):5.2f}, simplex it {np.mean([r['simplex'] for r in rows]):6.1f}"
                        f" per decision ({len(rows)} decisions)")
                if earlier is not None:
                    e = list(earlier.solve(sorted(folder.glob("*.json")), in_loop=True).values())
                    every["earlier"] += e
                    dj = np.array([(r["objective"] - x["J"]) / max(abs(x["J"]), 1e-3) for r, x in zip(rows, e)])
                    line += (f"\n  {'':{len(date) + len(ctrl) + 1}}  {earlier.rev}: CPU {stats([x['cpu'] for x in e])}"
                             f" | LPs {np.mean([x['lps'] for x in e]):5.2f}, simplex it "
                             f"{np.mean([x['simplex'] for x in e]):6.1f}; objective new vs {earlier.rev}: median "
                             f"{100 * np.median(dj):+.4f} %, worst {100 * dj.max():+.4f} %")
                print(line, flush=True)
                for n in loop_rooms or []:
                    rows_n = replay([tiled(pb, n) for pb in load_day(folder)], NEW_OPTIONS)
                    tiled_rows.setdefault(n, []).extend(rows_n)
                    print(f"  {date} {ctrl} tiled to {n} rooms, in-loop: new CPU {stats([r['cpu_ms'] / 1e3 for r in rows_n])}"
                          f" | LPs {np.mean([r['lps'] for r in rows_n]):5.2f}, simplex it "
                          f"{np.mean([r['simplex'] for r in rows_n]):6.1f} per decision", flush=True)
    new = every["new"]
    print(f"  all in-loop decisions ({len(new)}): new CPU {stats([r['cpu_ms'] / 1e3 for r in new])} | LPs "
          f"{np.mean([r['lps'] for r in new]):5.2f}, simplex it {np.mean([r['simplex'] for r in new]):6.1f} per decision")
    for n, rows_n in tiled_rows.items():
        print(f"  all in-loop decisions tiled to {n} rooms ({len(rows_n)}; each day's 5-room decisions tiled into zones of 5 "
              f"rooms, solved in sequence with the previous tiled decision's plan and LP bases carried): new CPU "
              f"{stats([r['cpu_ms'] / 1e3 for r in rows_n])} | LPs {np.mean([r['lps'] for r in rows_n]):5.2f}, simplex it "
              f"{np.mean([r['simplex'] for r in rows_n]):6.1f} per decision")
    if every["earlier"]:
        e = every["earlier"]
        print(f"  all in-loop decisions ({len(e)}): {earlier.rev if earlier else ''} CPU {stats([x['cpu'] for x in e])} | LPs "
              f"{np.mean([x['lps'] for x in e]):5.2f}, simplex it {np.mean([x['simplex'] for x in e]):6.1f} per decision")


def scaling_files(files: list[Path], count: int) -> list[Path]:
    """The scaling runs' instances: ``count`` of the warm-started ones among ``files``, evenly spread."""
    warm_files = [f for f in files if load_instance(f)[1] is not None]
    return warm_files[::max(1, len(warm_files) // max(count, 1))][:count]


def run_scaling(files: list[Path], rooms: list[int], previous: bool, count: int, earlier: EarlierCommit | None,
                detail: bool = False) -> None:
    """Each of ``count`` warm-started instances tiled to every size of ``rooms`` and solved once, cold (no
    previous decision's basis: the first LP starts from the tiled warm plan's own point)."""
    files = scaling_files(files, count)
    if not files:
        print("\nscaling: no instance with a warm start among those given (the first decision of a day has none); "
              "nothing to tile")
        return
    print(f"\nscaling, cold ({len(files)} instances tiled; zones of 5 equal-split rooms sharing one AHU; each solved once "
          "from its tiled warm start, without a previous decision's LP basis)")
    for n in rooms:
        probs = [tiled_pair(*load_instance(f), n) for f in files]      # type: ignore[arg-type]  # warm starts exist
        for label, make in (("new", new_solver), ("previous", ScpMpcSolver)) if previous and n <= 20 else (("new", new_solver),):
            pool = SolverPool(make)
            for q, _ in probs:
                pool.get(q)
            cpu, wall, statuses, rows = [], [], [], []
            for q, wq in probs:
                s = pool.get(q)
                with Timed() as t:
                    r = s.solve(q, wq)
                cpu.append(t.cpu)
                wall.append(t.wall)
                statuses.append(r.status)
                rows.append(dict(name=q.name, cpu=t.cpu, lps=r.lp_solves, simplex=r.simplex_iterations,
                                 J=r.evaluation.objective))
            hits = sum(st in ("wallclock-guard", "time-budget") for st in statuses)
            margin = f", rows by need {pool.solvers[0].row_margin_k:g} K" if label == "new" else ""
            print(f"  {n:3d} rooms {label:9s}: build {pool.build_s:6.2f} s | CPU {stats(cpu)} | wall {stats(wall)} | "
                  f"wall-clock guard hits {hits}/{len(probs)} | LPs {np.mean([r['lps'] for r in rows]):5.2f}, simplex it "
                  f"{np.mean([r['simplex'] for r in rows]):6.0f} per decision | objective sum {sum(r['J'] for r in rows):.3f} kWh"
                  f"{margin}", flush=True)
            if detail:
                for f, r in zip(files, rows):
                    print(f"      {f.stem[:36]:36s} CPU {r['cpu'] * 1e3:8.1f} ms  LPs {r['lps']:3d}  simplex {r['simplex']:5d}"
                          f"  J {r['J']:.6f} kWh")
            if label == "new":
                new_rows = rows
        if earlier is not None:
            e = list(earlier.solve(files, rooms=n).values())
            hits = sum(r["status"] in ("wallclock-guard", "time-budget") for r in e)
            dj = np.array([(r["J"] - x["J"]) / max(abs(x["J"]), 1e-3) for r, x in zip(new_rows, e)])
            print(f"  {n:3d} rooms {earlier.rev:9s}: CPU {stats([r['cpu'] for r in e])} | wall "
                  f"{stats([r['wall'] for r in e])} | wall-clock guard hits {hits}/{len(e)} | LPs "
                  f"{np.mean([r['lps'] for r in e]):5.2f}, simplex it {np.mean([r['simplex'] for r in e]):6.0f} per decision"
                  f" | objective new vs {earlier.rev} per instance: median {100 * np.median(dj):+.3f} %, worst "
                  f"{100 * dj.max():+.3f} %, best {100 * dj.min():+.3f} %", flush=True)


def main() -> None:
    warnings.filterwarnings("ignore", module="do_mpc")         # optional-feature notices of do-mpc
    warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instances", nargs="*", default=[str(INSTANCE_DIR)])
    ap.add_argument("--no-dompc", action="store_true")
    ap.add_argument("--no-previous", action="store_true")
    ap.add_argument("--compare-commit", default=EARLIER_COMMIT,
                    help=f"also solve every instance with this commit's solver (default {EARLIER_COMMIT}: the second round)")
    ap.add_argument("--no-compare", action="store_true", help="no earlier commit")
    ap.add_argument("--row-margin", type=float, default=None,
                    help="the new solver with rows by need at this margin [K] (ScpOptions.lp_row_margin_k)")
    ap.add_argument("--max-instances", type=int, default=0, help="instances solved cold, evenly spread (0 = all; the "
                    "scaling runs pick their --scaling-instances from all)")
    ap.add_argument("--rooms", type=int, nargs="*", default=[5, 20, 50])
    ap.add_argument("--scaling-instances", type=int, default=10)
    ap.add_argument("--scaling-detail", action="store_true", help="per instance: CPU, LPs, simplex iterations, objective")
    ap.add_argument("--loop-rooms", type=int, nargs="*", default=[20],
                    help="the in-loop days' decisions also tiled to these sizes and solved in sequence (none: skip)")
    ap.add_argument("--loop-days", default="2016-01-15,2016-07-15",
                    help="closed-loop days whose decisions are solved in sequence (comma-separated; bench_mpc_days.py's days)")
    ap.add_argument("--loop-controllers", default="mpc-ns,mpc-sa")
    ap.add_argument("--no-loop", action="store_true", help="no in-loop decisions")
    ap.add_argument("--scp", nargs="*", default=[], metavar="NAME=VALUE",
                    help="ScpOptions fields of the new solver (Python literals), e.g. stop_on_reject=True")
    args = ap.parse_args()
    global NEW_OPTIONS
    earlier = None if args.no_compare else EarlierCommit(args.compare_commit)
    if args.row_margin is not None:
        NEW_OPTIONS = ScpOptions(lp_row_margin_k=args.row_margin)
        print(f"new solver: rows by need, margin {args.row_margin} K")
    if args.scp:
        import ast
        import dataclasses
        fields = {}
        for item in args.scp:
            name, _, value = item.partition("=")
            fields[name] = ast.literal_eval(value)
        NEW_OPTIONS = dataclasses.replace(NEW_OPTIONS, **fields)
        print(f"new solver options: {fields}")
    print(f"machine load at start: {os.getloadavg()[0]:.1f} (2 cores; may be shared: CPU time is the primary figure)")
    files: list[Path] = []
    all_files: list[Path] = []          # the scaling runs pick from every instance, whatever --max-instances says
    for d in args.instances:
        group = sorted(Path(d).glob("*.json"))
        all_files += group
        if args.max_instances:
            group = group[::max(1, len(group) // args.max_instances)][:args.max_instances]
        print(f"\n== {d}: {len(group)} instances")
        run_set(group, previous=not args.no_previous, dompc=not args.no_dompc, earlier=earlier)
        files += group
    if not args.no_loop:
        run_loop_days(args.loop_days.split(","), args.loop_controllers.split(","), earlier, loop_rooms=args.loop_rooms)
    if args.rooms:
        run_scaling(all_files, args.rooms, previous=not args.no_previous, count=args.scaling_instances, earlier=earlier,
                    detail=args.scaling_detail)


if __name__ == "__main__":
    main()
