"""A building run against its simulated twin: `thermalsim run` of a BMS scenario (default the
bundled winter-day-mpc-sa-bms: a winter day of the SPOT-aware MPC against the virtual BACnet
building at 300 x real time, every service its own process) and the same scenario with the
plant simulated, in-process (thermalsim.bms.compare.simulated_twin). Prints energy and
discomfort of both, their difference, the pacing figures of the building run (late ticks,
ticks behind the building, late writes) and the CPU (process + children) and wall time of
each. On a shared machine the building run's agreement depends on the load (decisions that
miss their wall-clock budget act late); CPU time is the steadier cost figure.

    python benchmarks/bench_bms.py [--scenario winter-day-mpc-sa-bms] [--hours H] [--out DIR]
"""
from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _cpu_children() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run(argv: list[str]) -> tuple[float, float, str]:
    cpu0, t0 = _cpu_children(), time.monotonic()
    p = subprocess.run([sys.executable, "-m", "thermalsim", *argv], capture_output=True, text=True)
    wall, cpu = time.monotonic() - t0, _cpu_children() - cpu0
    if p.returncode != 0:
        sys.exit(f"{' '.join(argv)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return cpu, wall, p.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="winter-day-mpc-sa-bms", help="a BMS scenario (bundled name or path)")
    ap.add_argument("--hours", type=float, help="run only this many hours (a multiple of 10 min)")
    ap.add_argument("--out", help="output folder (default: a temporary one)")
    args = ap.parse_args()

    from thermalsim.analysis.report import run_kpis
    from thermalsim.bms.compare import compare, simulated_twin
    from thermalsim.recording.reader import load_run
    from thermalsim.scenario import bundled_scenario_path, load_scenario

    src = Path(args.scenario) if Path(args.scenario).exists() else bundled_scenario_path(args.scenario)
    sc = load_scenario(src)
    out = Path(args.out or tempfile.mkdtemp(prefix="bench-bms-"))
    out.mkdir(parents=True, exist_ok=True)
    text = src.read_text()
    if sc.bms_point_map is not None:      # absolute, so the copies work from another folder
        text = re.sub(r'^point_map\s*=.*$', f'point_map = "{sc.bms_point_map}"', text, flags=re.M)
    if args.hours:
        text = re.sub(r"^days\s*=.*$", lambda m: f"{m.group(0)}\nduration_h = {args.hours}", text, count=1,
                      flags=re.M)
    bms_path, sim_path = out / "building.toml", out / "simulated.toml"
    bms_path.write_text(text)
    sim_path.write_text(simulated_twin(text))
    bsc = load_scenario(bms_path)
    print(f"scenario    {src.name}: {bsc.n_ticks} ticks at {bsc.pacing_speed:g} x real time "
          f"(command delay {bsc.command_delay_ticks} ticks); outputs in {out}")
    cpu_b, wall_b, _ = _run(["run", str(bms_path), "--out", str(out / "building"), "--no-progress"])
    cpu_s, wall_s, _ = _run(["run", str(sim_path), "--in-process", "--out", str(out / "simulated"),
                             "--no-progress"])
    bms = load_run(next((out / "building").glob("*.mcap")))
    sim = load_run(next((out / "simulated").glob("*.mcap")))
    kb, ks = run_kpis(bms)[0], run_kpis(sim)[0]
    for line in compare(sim, bms, ks, kb).lines():
        print(line)
    print(f"pacing      {kb.get('pace_late_ticks_n', float('nan')):.0f} late ticks (max "
          f"{kb.get('pace_max_late_s', float('nan')):.3f} s past their end); "
          f"{kb.get('bms_behind_ticks_n', float('nan')):.0f} ticks read behind the building; "
          f"{kb.get('bms_late_writes_n', float('nan')):.0f} ticks with writes after their end")
    lags = [int(m.group(1)) for _, topic, r in bms.errors if topic == "bms/clock"
            for m in [re.search(r"the run is (\d+) tick", r)] if m]
    print(f"read lag    {sum(lags) / bms.n_ticks:.2f} ticks on average, at most {max(lags, default=0)} "
          "(how far the building was ahead when the adapter read it)")
    print(f"building    CPU {cpu_b:.1f} s (all processes), wall {wall_b:.1f} s "
          f"({bsc.n_ticks * 30 / wall_b:.0f} x real time, start-up included)")
    print(f"simulated   CPU {cpu_s:.1f} s, wall {wall_s:.1f} s (in-process, logical time)")
    print("(machine shared with other work: wall figures move with its load)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
