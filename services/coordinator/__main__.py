"""``python -m thermalsim.services.coordinator``: the run's clock and Zenoh router.

The router accepts only the run's services, each authenticated with the password the launcher
issued (``--dictionary``: the router's ``user:password`` file; ``--credentials``: its own), and
lets each put and subscribe only where its declaration says (docs/security.md). With
``--tls-dir`` it listens on TLS with the run's certificate (``ca.pem``, ``router.pem``,
``router-key.pem``)."""
from __future__ import annotations

import argparse
import json
import logging
import os
import resource
import signal
import sys
from pathlib import Path

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.runtime.access import run_router_config, wire_limits
from thermalsim.runtime.bus import SessionRefused, ZenohBus
from thermalsim.runtime.certificates import tls_files_in
from thermalsim.runtime.plan import build_plan
from thermalsim.runtime.security import SecurityConfigError, read_credential
from thermalsim.scenario import load_scenario
from thermalsim.services.coordinator.core import Coordinator

log = logging.getLogger("thermalsim.coordinator")


def _raise(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _send_result(fd: int, result: dict[str, object]) -> None:
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(result))
    except OSError as exc:          # the launcher is gone: nobody to tell
        log.warning("could not hand the result to the launcher: %s", exc)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="thermalsim.services.coordinator", description="Run the ThermalSim coordinator.")
    p.add_argument("--scenario", required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--endpoint", required=True, help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--credentials", required=True, help="the router's own credential file (JSON, mode 0600)")
    p.add_argument("--dictionary", required=True, help="the run's user:password file (mode 0600)")
    p.add_argument("--tls-dir", help="listen on TLS with ca.pem, router.pem and router-key.pem from this folder")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--result-fd", type=int, help="write the run's status (JSON) to this inherited pipe "
                                                 "(the launcher's; a file would fail on a full disk)")
    p.add_argument("--log-level", default="INFO")
    p.add_argument("--stall-timeout", type=float, default=600.0,
                   help="abort when no service completes a tick for this long [s] (a backstop: a service "
                        "past its progress deadline is named sooner)")
    p.add_argument("--progress-grace", type=float, default=None,
                   help="override the scenario's bus.progress_grace_s [s]")
    args = p.parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level.upper(), logging.INFO),
                        format="%(asctime)s coordinator %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _raise)
    try:
        sc = load_scenario(args.scenario)
        plan = build_plan(sc, args.run_id)
        limits = wire_limits(sc)
        tls = tls_files_in(args.tls_dir) if args.tls_dir else None
        config = run_router_config(plan.graph, args.run_id, args.endpoint, router=read_credential(args.credentials),
                                   dictionary_file=Path(args.dictionary), limits=limits, tls=tls)
    except (ConfigError, SecurityConfigError, ValueError, FileNotFoundError) as exc:
        print(f"coordinator: {exc}", file=sys.stderr)
        return int(ExitCode.BAD_INPUT)
    try:
        with ZenohBus(config) as bus:
            result = Coordinator(sc, args.run_id, bus, plan, limits, progress=not args.no_progress,
                                 stall_timeout_s=args.stall_timeout, progress_grace_s=args.progress_grace).run()
    except SessionRefused as exc:
        print(f"coordinator: cannot listen on {args.endpoint}: {exc}", file=sys.stderr)
        return int(ExitCode.FAULT)
    except KeyboardInterrupt as exc:
        log.warning("interrupted (%s)", exc)
        return int(ExitCode.INTERRUPTED)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    log.info("CPU %.2f s user + %.2f s system (router included)", ru.ru_utime, ru.ru_stime)
    if args.result_fd is not None:
        _send_result(args.result_fd, {**result.__dict__, "cpu_s": ru.ru_utime + ru.ru_stime})
    if result.status != "complete":
        print(f"coordinator: run aborted: {result.reason}", file=sys.stderr)
        return int(ExitCode.FAULT)
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())
