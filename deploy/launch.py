"""Launch a run: every service a separate OS process on loopback Zenoh, or all in one process.

Multi-process: the scenario's services table is expanded and its connection graph checked
(thermalsim.runtime.plan) before anything starts; the coordinator starts first (it is the
Zenoh router, listening on a free loopback port); then every row of the table is spawned with
``python -m <module> --service <name>`` (fresh interpreters: never a fork after ``zenoh.open``). Each service logs to
``<out>/<run>.logs/<service>.log``. If any process exits early, or on SIGINT/SIGTERM, all
others are terminated (then killed after a grace period): no orphan is left.
"""
from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.declare import COORDINATOR
from thermalsim.runtime.plan import Plan, build_plan
from thermalsim.scenario import Scenario

log = logging.getLogger("thermalsim.launch")



@dataclass
class LaunchResult:
    exit_code: int
    mcap_path: Path | None
    wall_s: float
    processes: dict[str, int] = field(default_factory=dict)     # name -> exit code
    pids: dict[str, int] = field(default_factory=dict)
    message: str = ""


def validate_inputs(sc: Scenario) -> Plan:
    """Check the services table and its connection graph, and build every source core (no
    inputs: the data readers) once in the launcher, so a gap in the weather or a bad occupancy
    file is reported before any process starts."""
    plan = build_plan(sc)
    for name in plan.names:
        spec = plan.spec(name)
        if spec.is_source:
            plan.make_core(name, sc, sc.run_id)
    return plan


def _wait_port(port: int, timeout_s: float, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"coordinator exited with {proc.returncode} before listening")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"coordinator did not listen on port {port} within {timeout_s} s")


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


class Launcher:
    def __init__(self, sc: Scenario, scenario_path: str, out_dir: Path, *, progress: bool = True,
                 log_level: str = "INFO", grace_s: float = 10.0, port: int | None = None,
                 plan: Plan | None = None):
        self.sc = sc
        self.plan = plan or build_plan(sc)
        self.scenario_path = scenario_path
        self.out_dir = Path(out_dir)
        self.progress = progress
        self.log_level = log_level
        self.grace_s = grace_s
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.port = port

    @property
    def mcap_path(self) -> Path:
        return self.out_dir / f"{self.sc.run_id}.mcap"

    def _spawn(self, name: str, argv: list[str], log_path: Path | None) -> subprocess.Popen:
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        stderr = open(log_path, "w") if log_path else None
        proc = subprocess.Popen([sys.executable, *argv], stdin=subprocess.DEVNULL,
                                stdout=stderr if stderr else None, stderr=stderr if stderr else None, env=env)
        self.procs[name] = proc
        if log_path:
            self.logs[name] = log_path
        return proc

    def terminate_all(self, sig: int = signal.SIGTERM) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                try:
                    proc.send_signal(sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + self.grace_s
        for name, proc in self.procs.items():
            left = max(deadline - time.monotonic(), 0.1)
            try:
                proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) did not stop; killing it", name, proc.pid)
                proc.kill()
                proc.wait()

    def run(self) -> LaunchResult:
        t0 = time.monotonic()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        log_dir = self.out_dir / f"{self.sc.run_id}.logs"
        log_dir.mkdir(exist_ok=True)
        port = self.port or free_tcp_port()
        endpoint = f"tcp/127.0.0.1:{port}"
        run_id = self.sc.run_id
        common = ["--scenario", self.scenario_path, "--run-id", run_id, "--endpoint", endpoint,
                  "--log-level", self.log_level]
        old_int = signal.getsignal(signal.SIGINT)
        old_term = signal.getsignal(signal.SIGTERM)

        def on_signal(signum: int, _frame: object) -> None:
            raise KeyboardInterrupt(signal.Signals(signum).name)

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        message = ""
        try:
            coord_argv = ["-m", "thermalsim.services.coordinator", "--scenario", self.scenario_path,
                          "--run-id", run_id, "--endpoint", endpoint, "--log-level", self.log_level,
                          "--result-json", str(log_dir / "coordinator-result.json")]
            if not self.progress:
                coord_argv.append("--no-progress")
            coord = self._spawn(COORDINATOR, coord_argv, None)   # its progress bar goes to the terminal
            _wait_port(port, 30.0, coord)
            for row in self.plan.rows:
                argv = ["-m", row.module, *common, "--service", row.name]
                if self.plan.spec(row.name).records_all:
                    argv += ["--out", str(self.mcap_path)]
                self._spawn(row.name, argv, log_dir / f"{row.name}.log")
            log.info("started %d processes (coordinator + %d services) on %s", len(self.procs),
                     len(self.procs) - 1, endpoint)
            # watch: the coordinator ends the run; a service that dies is reported by the
            # coordinator (liveliness) - here we only make sure nothing is left behind.
            while coord.poll() is None:
                for name, proc in self.procs.items():
                    if name != COORDINATOR and proc.poll() not in (None, 0):
                        log.error("%s exited with code %s:\n%s", name, proc.returncode, _tail(self.logs[name]))
                        message = f"{name} exited with code {proc.returncode}"
                        # give the coordinator a moment to notice and abort cleanly
                        try:
                            coord.wait(timeout=5.0)
                        except subprocess.TimeoutExpired:
                            pass
                        break
                if message:
                    break
                time.sleep(0.1)
            # the coordinator has ended the run; services stop on its 'stop'/'abort'
            deadline = time.monotonic() + 30.0
            for name, proc in self.procs.items():
                try:
                    proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
                except subprocess.TimeoutExpired:
                    pass
        except KeyboardInterrupt as exc:
            message = f"interrupted ({exc})"
            log.warning("%s: stopping all processes", message)
        finally:
            self.terminate_all()
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
        codes = {n: p.returncode for n, p in self.procs.items()}
        failed = {n: c for n, c in codes.items() if c != 0}
        exit_code = 0 if not failed and not message else (codes.get(COORDINATOR) or 1)
        if failed and not message:
            message = "; ".join(f"{n} exited {c}" for n, c in failed.items())
        if exit_code == 0 and not self.mcap_path.exists():
            exit_code, message = 1, f"run finished but {self.mcap_path} is missing"
        if failed:
            for n in failed:
                if n in self.logs:
                    log.error("%s log tail:\n%s", n, _tail(self.logs[n]))
        return LaunchResult(exit_code, self.mcap_path if self.mcap_path.exists() else None,
                            time.monotonic() - t0, codes, {n: p.pid for n, p in self.procs.items()}, message)
