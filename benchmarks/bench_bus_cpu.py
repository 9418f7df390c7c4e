"""Where the multi-process runtime spends its CPU: per process, per thread, per tick.

Runs a scenario over Zenoh (the launcher: the same 11 processes as ``thermalsim run``)
``--repeat`` times, each in a fresh child process, and meanwhile samples ``/proc`` (Linux) for
every thread of every process of the run: CPU time (user + system) and voluntary context
switches (the times a thread went to sleep waiting - each one a later wake-up). Only the tick
loop counts: from the coordinator's "all services ready" to the last sample before each
process exits. Printed per process kind (the five SPOT agents are one kind, summed) and thread
kind (``python``: the Python threads, i.e. the main thread, Zenoh's per-subscriber callback
threads and the sender thread; ``rx``/``tx``/``app``/``acc``/``net``: Zenoh's runtimes):
microseconds of CPU per tick and switches per tick, medians over the runs. The sum over all
processes is the CPU a tick costs: on C cores, R ticks/s needs at most C / R s per tick
(2 cores at 930 ticks/s: 2.15 ms).

``--baseline-ref REF`` also runs the runtime of git REF (laid out as the installed package, as
benchmarks/bench_sim_speed.py does), alternating with this checkout, and prints the ratio of
the per-tick CPU sums pair by pair - on a shared machine the load drifts, pairing keeps the
ratio meaningful. ``--env NAME=VALUE`` sets a variable for this checkout's runs only (e.g.
``ZENOH_RUNTIME=...`` to try Zenoh's thread layout; docs/bus-performance.md).

CPU time moves much less with others' load than wall time; it is the primary figure.

    python benchmarks/bench_bus_cpu.py [--scenario winter-day] [--repeat 3] [--baseline-ref main]
                                       [--env NAME=VALUE ...]
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sim_speed import build_overlay  # noqa: E402

DRIVER = r'''
import json, sys
from pathlib import Path
from thermalsim.scenario import load_scenario
from thermalsim.deploy.launch import Launcher
sc = load_scenario(sys.argv[1])
res = Launcher(sc, sc.path, Path(sys.argv[2]), progress=False).run()
print("RESULT " + json.dumps({"exit_code": res.exit_code, "message": res.message, "n_ticks": sc.n_ticks,
                              "loop_s": res.coordinator.get("loop_s", 0.0)}))
'''

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
#: how often /proc is sampled [s]; a process's last sample before it exits is its figure
POLL_S = 0.1

ThreadKey = tuple[int, int]                       # (pid, tid)
ThreadSample = tuple[str, float, int]             # (thread name, CPU s, voluntary switches)


def process_kind(cmdline: list[str]) -> str:
    """A service's row name (SPOT agents as one kind), the coordinator, or the launcher."""
    if "--service" in cmdline:
        i = cmdline.index("--service")
        return re.sub(r"-room\d+$", "-*", cmdline[i + 1]) if i + 1 < len(cmdline) else "?"
    return "coordinator" if any("coordinator" in a for a in cmdline) else "launcher"


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for tid in os.listdir(f"/proc/{p}/task"):
                try:
                    todo += [int(c) for c in Path(f"/proc/{p}/task/{tid}/children").read_text().split()]
                except OSError:
                    pass
        except OSError:
            pass
    return out


def _sample(pid: int, kinds: dict[int, str]) -> dict[ThreadKey, ThreadSample]:
    res: dict[ThreadKey, ThreadSample] = {}
    for p in _descendants(pid):
        try:
            cmd = Path(f"/proc/{p}/cmdline").read_text().split("\0")
            if cmd[0]:                       # (empty for a zombie)
                kinds[p] = process_kind(cmd)     # each time: a child before its exec shows the parent's
            tids = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for tid in tids:
            try:
                stat = Path(f"/proc/{p}/task/{tid}/stat").read_text()
                status = Path(f"/proc/{p}/task/{tid}/status").read_text()
            except OSError:
                continue
            name = stat[stat.index("(") + 1:stat.rindex(")")]
            f = stat[stat.rindex(")") + 2:].split()
            vol = int(status.split("\nvoluntary_ctxt_switches:")[1].split()[0])
            res[(p, int(tid))] = (name, (int(f[11]) + int(f[12])) / _CLK_TCK, vol)
    return res


def measure(scenario: str, out: Path, env: dict[str, str]) -> dict[str, object]:
    """One run: per (process kind, thread kind) CPU s and switches during the tick loop."""
    out.mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, scenario, str(out)], cwd=str(out), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready = threading.Event()
    tail: collections.deque[str] = collections.deque(maxlen=40)

    def watch() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            tail.append(line)
            if re.search(r"all \d+ services ready", line):
                ready.set()

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    kinds: dict[int, str] = {}
    base: dict[ThreadKey, ThreadSample] | None = None
    last: dict[ThreadKey, ThreadSample] = {}
    while proc.poll() is None:
        snap = _sample(proc.pid, kinds)
        if base is None and ready.is_set():
            base = snap
        if base is not None:
            last.update(snap)
        time.sleep(POLL_S)
    stdout = proc.stdout.read() if proc.stdout else ""
    watcher.join(5.0)
    line = next((x for x in stdout.splitlines() if x.startswith("RESULT ")), None)
    result = json.loads(line[len("RESULT "):]) if line else None
    if proc.returncode != 0 or result is None or result["exit_code"] != 0 or base is None:
        raise RuntimeError(f"run failed ({proc.returncode}): {result}\n{''.join(tail)[-3000:]}")
    cpu: collections.Counter[tuple[str, str]] = collections.Counter()
    switches: collections.Counter[tuple[str, str]] = collections.Counter()
    for key, (name, c, v) in last.items():
        _, c0, v0 = base.get(key, (name, 0.0, 0))
        thread = re.sub(r"-\d+$", "", name)
        cpu[(kinds.get(key[0], "?"), thread)] += c - c0
        switches[(kinds.get(key[0], "?"), thread)] += v - v0
    return {"n_ticks": result["n_ticks"], "loop_s": result["loop_s"],
            "cpu": {f"{k}|{t}": v for (k, t), v in cpu.items()},
            "switches": {f"{k}|{t}": v for (k, t), v in switches.items()}}


def summarise(label: str, runs: list[dict[str, object]]) -> float:
    """Print one runtime's table; return its median CPU per tick summed over processes [µs]."""
    n = float(runs[0]["n_ticks"])   # type: ignore[arg-type]
    keys = sorted({k for r in runs for k in r["cpu"]})   # type: ignore[attr-defined]
    med_cpu = {k: statistics.median(r["cpu"].get(k, 0.0) for r in runs) for k in keys}   # type: ignore[attr-defined]
    med_sw = {k: statistics.median(r["switches"].get(k, 0) for r in runs) for k in keys}   # type: ignore[attr-defined]
    per_kind: collections.defaultdict[str, float] = collections.defaultdict(float)
    for k, v in med_cpu.items():
        per_kind[k.split("|")[0]] += v
    sums = [sum(r["cpu"].values()) / n * 1e6 for r in runs]   # type: ignore[attr-defined]
    loops = [float(r["loop_s"]) for r in runs]   # type: ignore[arg-type]
    print(f"\n{label}: per tick of the loop, medians of {len(runs)} runs")
    print(f"{'process':<13}{'CPU us':>8}  threads (CPU us / voluntary switches)")
    for kind in sorted(per_kind, key=lambda x: -per_kind[x]):
        if per_kind[kind] / n * 1e6 < 1:
            continue
        parts = [f"{k.split('|')[1]} {med_cpu[k] / n * 1e6:.0f}/{med_sw[k] / n:.1f}"
                 for k in sorted(med_cpu, key=lambda x: -med_cpu[x]) if k.startswith(kind + "|")
                 and med_cpu[k] / n * 1e6 >= 1]
        print(f"{kind:<13}{per_kind[kind] / n * 1e6:8.0f}  " + ", ".join(parts))
    total_sw = statistics.median(sum(r["switches"].values()) for r in runs) / n   # type: ignore[attr-defined]
    med_sum, med_loop = statistics.median(sums), statistics.median(loops)
    print(f"{'sum':<13}{med_sum:8.0f}  {total_sw:.1f} switches/tick; loop wall {med_loop:.2f} s "
          f"({n / med_loop:.0f} ticks/s); CPU-bound ceiling on {os.cpu_count()} cores "
          f"{(os.cpu_count() or 1) / (med_sum * 1e-6):.0f} ticks/s")
    return med_sum


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="winter-day")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-ref", help="git ref of a runtime to compare with, run alternately")
    ap.add_argument("--env", action="append", default=[], metavar="NAME=VALUE",
                    help="an environment variable for this checkout's runs (repeatable)")
    args = ap.parse_args()
    if not Path("/proc/self/task").is_dir():
        sys.exit("bench_bus_cpu: needs Linux /proc")
    this_env = dict(os.environ)
    for item in args.env:
        name, _, value = item.partition("=")
        this_env[name] = value
    runtimes: list[tuple[str, dict[str, str]]] = [("this", this_env)]
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline_ref:
            pkg = build_overlay(args.baseline_ref, Path(tmp) / "base")
            runtimes.append((args.baseline_ref, {**os.environ, "PYTHONPATH": str(pkg)}))
        results: dict[str, list[dict[str, object]]] = {label: [] for label, _ in runtimes}
        for i in range(args.repeat):
            for label, env in runtimes:
                r = measure(args.scenario, Path(tmp) / f"{label[:8]}-{i}", env)
                results[label].append(r)
                n = float(r["n_ticks"])   # type: ignore[arg-type]
                print(f"  run {i + 1}/{args.repeat} {label:<10} loop {r['loop_s']:.2f} s, "
                      f"CPU {sum(r['cpu'].values()) / n * 1e6:.0f} us/tick (load {os.getloadavg()[0]:.1f})",  # type: ignore[attr-defined]
                      flush=True)
    print(f"\nscenario {args.scenario}; {os.cpu_count()} cores; load average now {os.getloadavg()[0]:.1f}")
    for label, _ in runtimes:
        summarise(label, results[label])
    if args.baseline_ref:
        ratios = [sum(a["cpu"].values()) / sum(b["cpu"].values())   # type: ignore[attr-defined]
                  for a, b in zip(results["this"], results[args.baseline_ref])]
        walls = [float(a["loop_s"]) / float(b["loop_s"])   # type: ignore[arg-type]
                 for a, b in zip(results["this"], results[args.baseline_ref])]
        print(f"\nthis / {args.baseline_ref}, pair by pair: CPU per tick "
              f"{', '.join(f'{x:.3f}' for x in ratios)} (median {statistics.median(ratios):.3f}); "
              f"loop wall {', '.join(f'{x:.2f}' for x in walls)} (median {statistics.median(walls):.2f})")


if __name__ == "__main__":
    main()
