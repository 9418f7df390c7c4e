"""Launch a run: every service a separate OS process on loopback Zenoh, or all in one process.

Multi-process: the scenario's services table is expanded and its connection graph checked
(thermalsim.runtime.plan) before anything starts. Then:

1. security (``prepare_run_security``): a fresh password per service and for the router in
   ``<out>/<run>.secrets/`` (0700, files 0600; with ``[bus] tls`` also a run CA and router
   certificate), and the listen endpoint checked (anything but loopback needs TLS);
2. the coordinator starts first (it is the Zenoh router: authenticated, access control
   derived from the declarations, size filters; listening on a free port);
3. every row of the table is spawned with ``python -m <module> --service <name>
   --credentials <its file>`` (fresh interpreters: never a fork after ``zenoh.open``; no
   password on a command line). Each service logs to ``<out>/<run>.logs/<service>.log``;
4. when the coordinator ends the run, the services stop; anything left is terminated (then
   killed after a grace period) and the secrets are deleted: no orphan, no live password.

The exit code follows docs/exit-codes.md (``outcome``): the coordinator's verdict names the
service an abort blames (a stopped process is said to be stopped), a service that could not
write its output gives 4 with its message, a coordinator killed by a signal gives 1 with a
message saying so - never a negative or signal-derived code.
"""
from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from thermalsim.exitcodes import ExitCode
from thermalsim.runtime.access import RunAccess, certificate_hosts, endpoints, prepare_run_access
from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.declare import COORDINATOR
from thermalsim.runtime.plan import Plan, build_plan
from thermalsim.runtime.security import check_listen_endpoints
from thermalsim.scenario import Scenario

log = logging.getLogger("thermalsim.launch")

#: how long the launcher waits for the services after the coordinator has ended the run [s]
SERVICE_EXIT_WAIT_S = 30.0
#: how long the launcher waits for the coordinator's verdict once the run is ending [s] (it
#: waits up to 15 s for the services to stop after an abort)
COORDINATOR_VERDICT_WAIT_S = 60.0
#: the recording's name for each way a run can end (thermalsim/recording/writer.py)
RECORDING_SUFFIXES = (".mcap", ".aborted.mcap", ".interrupted.mcap", ".mcap.partial")


@dataclass
class LaunchResult:
    exit_code: int
    mcap_path: Path | None                   # the complete recording, if the run completed
    wall_s: float
    processes: dict[str, int] = field(default_factory=dict)     # name -> exit code
    pids: dict[str, int] = field(default_factory=dict)
    message: str = ""
    recording: Path | None = None            # whatever recording is left (complete or labelled)
    blamed: tuple[str, ...] = ()             # the service(s) an abort names
    coordinator: dict[str, Any] = field(default_factory=dict)   # the coordinator's verdict (CoordinatorResult fields, cpu_s)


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


# -- security setup (credentials, TLS, endpoints) ---------------------------------------------------

@dataclass(frozen=True)
class RunSecurity:
    """Where the router listens, where services connect, and the run's secrets on disk."""

    listen: str
    connect: str
    access: RunAccess

    def coordinator_args(self) -> list[str]:
        args = ["--credentials", str(self.access.router_credential_file),
                "--dictionary", str(self.access.dictionary_file)]
        if self.access.tls is not None:
            args += ["--tls-dir", str(self.access.tls.ca_certificate.parent)]
        return args

    def service_args(self, name: str) -> list[str]:
        args = ["--credentials", str(self.access.credential_file(name))]
        if self.access.tls is not None:
            args += ["--ca-certificate", str(self.access.tls.ca_certificate)]
        return args


def prepare_run_security(sc: Scenario, plan: Plan, out_dir: Path, port: int, *, tls: bool) -> RunSecurity:
    """Check the listen endpoint, then write the run's credentials (and TLS material)."""
    listen, connect = endpoints(sc.bus.listen_host, port, tls)
    check_listen_endpoints([listen], tls)
    access = prepare_run_access(out_dir / f"{sc.run_id}.secrets", plan.names,
                                tls_hosts=certificate_hosts(sc.bus.listen_host) if tls else None)
    return RunSecurity(listen, connect, access)


# -- outcome --------------------------------------------------------------------------------------

def process_state(pid: int) -> str | None:
    """A process's state letter from /proc (R, S, D, T stopped, Z zombie), None if unknown."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def outcome(codes: Mapping[str, int | None], coordinator: Mapping[str, Any] | None, *, interrupted: str = "",
            service_reasons: Mapping[str, str] | None = None, stopped: frozenset[str] = frozenset(),
            pid: Mapping[str, int] | None = None) -> tuple[int, str, tuple[str, ...]]:
    """The run's exit code (docs/exit-codes.md), its one-line message and who is blamed.

    ``codes``: every process's exit code (negative: killed by that signal; None: still
    running); ``coordinator``: the coordinator's result (``--result-json``) if it wrote one;
    ``service_reasons``: what a failed service said last; ``stopped``: processes found stopped.
    Pure: the launcher gathers the facts.
    """
    reasons = dict(service_reasons or {})
    pids = dict(pid or {})
    if interrupted:
        return int(ExitCode.INTERRUPTED), interrupted, ()
    coord = codes.get(COORDINATOR)
    if coord is not None and coord < 0:
        return int(ExitCode.FAULT), (f"the coordinator (pid {pids.get(COORDINATOR, '?')}) was killed by "
                                     f"{_signal_name(coord)}: the run's router is gone, so the run is lost; the "
                                     "services stopped and the recording so far is labelled aborted"), (COORDINATOR,)
    failed = {n: c for n, c in codes.items() if c not in (0, None) and n != COORDINATOR}
    output_errors = sorted(n for n, c in failed.items() if c == int(ExitCode.OUTPUT_ERROR))
    if output_errors:
        n = output_errors[0]
        return int(ExitCode.OUTPUT_ERROR), f"{n}: {reasons.get(n, 'could not write its output')}", (n,)
    if coordinator is not None and coordinator.get("status") == "aborted":
        blamed = tuple(str(b) for b in coordinator.get("blamed") or ())
        message = f"run aborted: {coordinator.get('reason', '')}"
        for b in blamed:
            if b in stopped:
                message += f"; {b} (pid {pids.get(b, '?')}) is stopped (SIGSTOP)"
        bad_input = sorted(n for n, c in failed.items() if c == int(ExitCode.BAD_INPUT))
        if bad_input:
            return int(ExitCode.BAD_INPUT), f"{message}; {bad_input[0]}: {reasons.get(bad_input[0], 'bad input')}", \
                tuple(bad_input)
        return int(ExitCode.FAULT), message, blamed
    if coord == int(ExitCode.BAD_INPUT):
        return int(ExitCode.BAD_INPUT), reasons.get(COORDINATOR, "the coordinator refused its input"), (COORDINATOR,)
    if coord not in (0, None) or failed:
        culprits = [n for n in codes if codes[n] not in (0, None)]
        text = "; ".join(f"{n} exited with code {codes[n]}" + (f" ({reasons[n]})" if n in reasons else "")
                         for n in culprits)
        return int(ExitCode.FAULT), text or "a process failed", tuple(culprits)
    return int(ExitCode.OK), "", ()


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


def _last_error(path: Path) -> str | None:
    """The last ERROR line of a service log, without its time stamp and service name."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        head, sep, rest = line.partition(" ERROR ")
        if sep:
            return rest.strip()
    return None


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


class Launcher:
    def __init__(self, sc: Scenario, scenario_path: str, out_dir: Path, *, progress: bool = True,
                 log_level: str = "INFO", grace_s: float = 10.0, port: int | None = None,
                 plan: Plan | None = None, tls: bool | None = None, coordinator_args: tuple[str, ...] = ()):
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
        self.tls = sc.bus.tls if tls is None else tls
        self.coordinator_extra = list(coordinator_args)      # e.g. ("--progress-grace", "2")
        self.security: RunSecurity | None = None

    @property
    def mcap_path(self) -> Path:
        return self.out_dir / f"{self.sc.run_id}.mcap"

    def _recordings(self) -> list[Path]:
        return [p for s in RECORDING_SUFFIXES if (p := self.out_dir / f"{self.sc.run_id}{s}").exists()]

    def recording(self) -> Path | None:
        """The recording the run left (the newest of complete, aborted, interrupted, partial)."""
        found = self._recordings()
        return max(found, key=lambda p: p.stat().st_mtime_ns) if found else None

    def _remove_stale_recordings(self) -> None:
        """An aborted, interrupted or partial recording of an earlier attempt at this run is
        superseded by this one (a complete one stays until this run replaces it)."""
        for p in self._recordings():
            if p != self.mcap_path:
                p.unlink(missing_ok=True)

    def _spawn(self, name: str, argv: list[str], log_path: Path | None, pass_fds: tuple[int, ...] = ()
               ) -> subprocess.Popen:
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        stderr = open(log_path, "w") if log_path else None
        proc = subprocess.Popen([sys.executable, *argv], stdin=subprocess.DEVNULL,
                                stdout=stderr if stderr else None, stderr=stderr if stderr else None, env=env,
                                pass_fds=pass_fds)
        self.procs[name] = proc
        if log_path:
            self.logs[name] = log_path
        return proc

    def _signal(self, names: list[str], sig: int) -> None:
        for name in names:
            proc = self.procs.get(name)
            if proc is not None and proc.poll() is None:
                try:
                    proc.send_signal(sig)
                    proc.send_signal(signal.SIGCONT)     # a stopped process acts on the signal
                except ProcessLookupError:
                    pass

    def terminate_all(self, sig: int = signal.SIGTERM) -> None:
        self._signal(list(self.procs), sig)
        deadline = time.monotonic() + self.grace_s
        for name, proc in self.procs.items():
            left = max(deadline - time.monotonic(), 0.1)
            try:
                proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) did not stop; killing it", name, proc.pid)
                proc.kill()
                proc.wait()

    def _stop_blamed(self, names: list[str]) -> None:
        """SIGTERM (and SIGCONT) to the services an abort blames; any still there after the
        grace period is killed - a wedged process may never get to its signal handler."""
        self._signal(names, signal.SIGTERM)
        deadline = time.monotonic() + self.grace_s
        for name in names:
            proc = self.procs.get(name)
            if proc is None:
                continue
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) is wedged and did not stop on SIGTERM; killing it", name, proc.pid)
                proc.kill()
                proc.wait()

    def _stopped(self) -> frozenset[str]:
        return frozenset(n for n, p in self.procs.items() if p.poll() is None and process_state(p.pid) == "T")

    def _wait_services(self, timeout_s: float) -> None:
        """Until every service has exited (stopped processes do not count: they never will)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            running = [n for n, p in self.procs.items() if p.poll() is None]
            if not running or set(running) <= self._stopped():
                return
            time.sleep(0.05)

    @staticmethod
    def _result_reader(fd: int) -> Callable[[], dict[str, Any] | None]:
        """Read the coordinator's result from the pipe in a thread from the start (a result
        larger than the pipe's buffer must not block the coordinator's exit); the returned
        function gives it once the coordinator has exited - None if it wrote none (killed,
        crashed)."""
        chunks: list[bytes] = []

        def drain() -> None:
            try:
                while block := os.read(fd, 65536):
                    chunks.append(block)
            except OSError:
                pass
            finally:
                os.close(fd)

        thread = threading.Thread(target=drain, name="coordinator-result", daemon=True)
        thread.start()

        def result(timeout_s: float = COORDINATOR_VERDICT_WAIT_S) -> dict[str, Any] | None:
            thread.join(timeout_s)    # until the coordinator exits (its end of the pipe closes)
            try:
                data = json.loads(b"".join(chunks) or b"null")
            except ValueError:
                return None
            return data if isinstance(data, dict) else None
        return result

    def run(self) -> LaunchResult:
        t0 = time.monotonic()
        self.out_dir.mkdir(parents=True, exist_ok=True)
        log_dir = self.out_dir / f"{self.sc.run_id}.logs"
        log_dir.mkdir(exist_ok=True)
        self._remove_stale_recordings()
        result_r, result_w = os.pipe()
        port = self.port or free_tcp_port()
        run_id = self.sc.run_id
        old_int = signal.getsignal(signal.SIGINT)
        old_term = signal.getsignal(signal.SIGTERM)

        def on_signal(signum: int, _frame: object) -> None:
            raise KeyboardInterrupt(signal.Signals(signum).name)

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        interrupted = ""
        stopped: frozenset[str] = frozenset()
        coordinator: dict[str, Any] | None = None
        try:
            security = self.security = prepare_run_security(self.sc, self.plan, self.out_dir, port, tls=self.tls)
            common = ["--scenario", self.scenario_path, "--run-id", run_id, "--endpoint", security.connect,
                      "--log-level", self.log_level]
            coord_argv = ["-m", "thermalsim.services.coordinator", "--scenario", self.scenario_path,
                          "--run-id", run_id, "--endpoint", security.listen, "--log-level", self.log_level,
                          "--result-fd", str(result_w), *security.coordinator_args(), *self.coordinator_extra]
            if not self.progress:
                coord_argv.append("--no-progress")
            # its progress bar goes to the terminal; its verdict comes back through the pipe
            coord = self._spawn(COORDINATOR, coord_argv, None, pass_fds=(result_w,))
            os.close(result_w)
            result_w = -1
            read_result = self._result_reader(result_r)
            result_r = -1                        # the reader thread closes it
            _wait_port(port, 30.0, coord)
            for row in self.plan.rows:
                argv = ["-m", row.module, *common, "--service", row.name, *security.service_args(row.name)]
                if self.plan.spec(row.name).records_all:
                    argv += ["--out", str(self.mcap_path)]
                self._spawn(row.name, argv, log_dir / f"{row.name}.log")
            log.info("started %d processes (coordinator + %d services) on %s%s", len(self.procs),
                     len(self.procs) - 1, security.listen, " (TLS)" if self.tls else "")
            # the coordinator ends the run; a service that dies is reported by the coordinator
            # (liveliness) - here we only make sure nothing is left behind
            while coord.poll() is None:
                failed = [n for n, p in self.procs.items() if n != COORDINATOR and p.poll() not in (None, 0)]
                if failed:
                    log.warning("%s exited with code %s", failed[0], self.procs[failed[0]].returncode)
                    try:                         # give the coordinator a moment to notice and abort cleanly
                        coord.wait(timeout=5.0)
                    except subprocess.TimeoutExpired:
                        pass
                    break
                time.sleep(0.1)
            coordinator = read_result()
            stopped = self._stopped()
            blamed = [str(b) for b in (coordinator or {}).get("blamed") or ()]
            if blamed:                           # wedged or stopped: it will not stop by itself
                self._stop_blamed(blamed)
            self._wait_services(SERVICE_EXIT_WAIT_S)
        except KeyboardInterrupt as exc:
            interrupted = f"interrupted ({exc})"
            log.warning("%s: stopping all processes", interrupted)
        finally:
            for fd in (result_r, result_w):
                if fd >= 0:
                    os.close(fd)
            self.terminate_all()
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGTERM, old_term)
            if self.security is not None:
                self.security.access.remove()
        codes = {n: p.returncode for n, p in self.procs.items()}
        reasons = {n: r for n in codes if codes[n] not in (0, None) and n in self.logs
                   and (r := _last_error(self.logs[n])) is not None}
        reasons.update({str(n): str(r) for n, r in ((coordinator or {}).get("fatal") or {}).items()})
        code, message, blamed_t = outcome(codes, coordinator, interrupted=interrupted, service_reasons=reasons,
                                          stopped=stopped, pid={n: p.pid for n, p in self.procs.items()})
        if code == 0 and not self.mcap_path.exists():
            code, message = int(ExitCode.FAULT), f"run finished but {self.mcap_path} is missing"
        if code != 0:
            for n, c in codes.items():
                if c not in (0, None) and n in self.logs and c != int(ExitCode.PEER_LOST):
                    log.error("%s log tail:\n%s", n, _tail(self.logs[n]))
        return LaunchResult(code, self.mcap_path if self.mcap_path.exists() else None, time.monotonic() - t0, codes,
                            {n: p.pid for n, p in self.procs.items()}, message, self.recording(), blamed_t,
                            dict(coordinator or {}))
