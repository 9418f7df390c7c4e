"""Co-simulation speed: this runtime vs the previous one, in-process and multi-process.

The previous runtime (the per-tick barrier with `done` messages, before the declared
services) is run from a git ref: its files are extracted with `git archive` into a temporary
folder laid out as the installed package and put first on PYTHONPATH, with this checkout's
virtual environment (the same dependencies). Each measurement runs in a fresh child process
(so CPU time is that run's alone), alternating runtimes, `--repeat` times; medians are
printed.

Figures per (runtime, mode):
  loop wall   from tick 0 to the last tick (multi-process: coordinator's "all services
              ready" to the plant's "run stop" log lines; in-process: the run minus building
              the cores)
  ticks/s     ticks / loop wall
  startup     wall before tick 0 (spawning, imports, data loading, handshake)
  CPU         user + system CPU of the whole run, the process and all its children [s]
  loop CPU    (in-process only) CPU of the run minus CPU of building the cores [s]

On a shared machine wall-clock figures move with others' load; CPU time moves much less.

    python benchmarks/bench_sim_speed.py [--scenario winter-day] [--repeat 3] [--baseline-ref REF]
                                         [--modes in-process,multi-process] [--no-baseline]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from datetime import datetime
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: the last commit with the lockstep runtime (tick barrier + `done` messages)
PREVIOUS_RUNTIME_REF = "209d174"

DRIVER = r'''
import json, resource, sys, time
from pathlib import Path
mode, scenario, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
from thermalsim.scenario import load_scenario
sc = load_scenario(scenario)

def cpu():
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime

result = {"n_ticks": sc.n_ticks}
if mode == "in-process":
    from thermalsim.runtime.inprocess import run_inprocess
    import thermalsim.runtime.plan as plan_mod
    names = plan_mod.build_plan(sc).names if hasattr(plan_mod, "build_plan") else plan_mod.service_names(sc)
    def build_cores():
        if hasattr(plan_mod, "build_plan"):
            p = plan_mod.build_plan(sc)
            return [p.make_core(n, sc, sc.run_id, out / "cores.mcap" if p.spec(n).records_all else None) for n in names]
        return [plan_mod.make_core(n, sc, sc.run_id, out / "cores.mcap") for n in names]
    import importlib
    # a campaign worker reuses pools across runs; a single run (this figure) builds its own
    try:                                            # (runtimes before the memo have no such module)
        memo = getattr(importlib.import_module("thermalsim.occupancy.setup"), "PROCESS_POOL_MEMO", None)
    except ImportError:
        memo = None
    build_cores()                                   # warm the data caches once, as a first run would
    if memo is not None:
        memo.clear()
    c0, w0 = cpu(), time.perf_counter()
    cores = build_cores()
    c1, w1 = cpu(), time.perf_counter()
    for core in cores:                              # close the throw-away recorder
        rec = getattr(core, "recorder", None)
        if rec is not None:
            rec.finish("aborted")
    if memo is not None:
        memo.clear()
    run_inprocess(sc, out / "run.mcap", progress=False)
    c2, w2 = cpu(), time.perf_counter()
    result.update(startup_s=w1 - w0, loop_s=(w2 - w1) - (w1 - w0), cpu_s=c2 - c1,
                  loop_cpu_s=(c2 - c1) - (c1 - c0))
else:
    import logging
    logging.basicConfig(level=logging.INFO)
    from thermalsim.deploy.launch import Launcher
    c0, w0 = cpu(), time.perf_counter()
    res = Launcher(sc, sc.path, out, progress=False).run()
    c1, w1 = cpu(), time.perf_counter()
    assert res.exit_code == 0, res.message
    result.update(wall_s=w1 - w0, cpu_s=c1 - c0, t_start=time.time() - (w1 - w0))
print("RESULT " + json.dumps(result))
'''


def build_overlay(ref: str, dest: Path) -> Path:
    """Lay out the files of ``ref`` as the installed ``thermalsim`` package under ``dest``."""
    src = dest / "src"
    src.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    pkg = dest / "pkg"
    shutil.copytree(src / "thermalsim", pkg / "thermalsim")
    for folder in ("protocols", "services", "deploy"):
        shutil.copytree(src / folder, pkg / "thermalsim" / folder)
    return pkg


_STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) ")


def _stamp(line: str) -> float:
    m = _STAMP.match(line)
    if not m:
        raise ValueError(f"no time stamp in {line!r}")
    return datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()


def measure(mode: str, scenario: str, pythonpath: str | None, out: Path) -> dict[str, float]:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out.mkdir(parents=True)
    proc = subprocess.run([sys.executable, "-c", DRIVER, mode, scenario, str(out)], env=env, cwd=str(out),
                          capture_output=True, text=True)
    line = next((x for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"{mode} run failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    r = json.loads(line[len("RESULT "):])
    if mode == "multi-process":
        log_dir = next(out.glob("*.logs"))
        lines = [x for x in proc.stderr.splitlines() if _STAMP.match(x)]
        t_ready = _stamp(next(x for x in lines if re.search(r"all \d+ services ready", x)))
        t_stop = _stamp(next(x for x in (log_dir / "plant.log").read_text().splitlines() if "run stop" in x))
        r["loop_s"] = t_stop - t_ready
        r["startup_s"] = t_ready - r["t_start"]
    r["ticks_per_s"] = r["n_ticks"] / r["loop_s"]
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="winter-day")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-ref", default=PREVIOUS_RUNTIME_REF, help="git ref of the previous runtime")
    ap.add_argument("--no-baseline", action="store_true", help="measure this runtime only")
    ap.add_argument("--modes", default="in-process,multi-process")
    args = ap.parse_args()
    modes = args.modes.split(",")
    runtimes: list[tuple[str, str | None]] = [("this", None)]
    with tempfile.TemporaryDirectory() as tmp:
        if not args.no_baseline:
            runtimes.append((f"previous ({args.baseline_ref})", str(build_overlay(args.baseline_ref, Path(tmp) / "base"))))
        results: dict[tuple[str, str], list[dict[str, float]]] = {}
        for i in range(args.repeat):
            for mode in modes:
                for label, pypath in runtimes:
                    r = measure(mode, args.scenario, pypath, Path(tmp) / f"{label[:4]}-{mode}-{i}")
                    results.setdefault((label, mode), []).append(r)
                    print(f"  run {i + 1}/{args.repeat} {label:<22} {mode:<14} loop {r['loop_s']:6.2f} s "
                          f"({r['ticks_per_s']:5.0f} ticks/s), CPU {r['cpu_s']:6.2f} s", flush=True)
    n = next(iter(results.values()))[0]["n_ticks"]
    print(f"\nscenario {args.scenario}: {n:.0f} ticks; medians of {args.repeat}; machine: {os.cpu_count()} cores "
          f"(load average now {os.getloadavg()[0]:.1f})")
    print(f"{'runtime':<24}{'mode':<15}{'loop wall s':>12}{'ticks/s':>9}{'startup s':>11}{'CPU s':>8}{'loop CPU s':>11}")
    med: dict[tuple[str, str], dict[str, float]] = {}
    for (label, mode), rs in results.items():
        m = {k: statistics.median(r[k] for r in rs) for k in rs[0] if isinstance(rs[0][k], (int, float))}
        med[(label, mode)] = m
        loop_cpu = f"{m['loop_cpu_s']:11.2f}" if "loop_cpu_s" in m else f"{'-':>11}"
        print(f"{label:<24}{mode:<15}{m['loop_s']:12.2f}{m['ticks_per_s']:9.0f}{m['startup_s']:11.2f}"
              f"{m['cpu_s']:8.2f}{loop_cpu}")
    for label, _ in runtimes:
        if (label, "in-process") in med and (label, "multi-process") in med:
            print(f"{label}: multi-process / in-process loop wall = "
                  f"{med[(label, 'multi-process')]['loop_s'] / med[(label, 'in-process')]['loop_s']:.2f}")
    if len(runtimes) == 2:
        for mode in modes:
            a, b = med[("this", mode)], med[(runtimes[1][0], mode)]
            print(f"{mode}: this / previous loop wall = {a['loop_s'] / b['loop_s']:.2f}, "
                  f"CPU = {a['cpu_s'] / b['cpu_s']:.2f}")


if __name__ == "__main__":
    main()
