"""``python -m thermalsim.services.coordinator``: the run's clock and Zenoh router."""
from __future__ import annotations

import argparse
import json
import logging
import resource
import signal
import sys

from thermalsim.building import ConfigError
from thermalsim.exitcodes import ExitCode
from thermalsim.runtime.bus import ZenohBus
from thermalsim.runtime.plan import build_plan
from thermalsim.scenario import load_scenario
from thermalsim.services.coordinator.core import Coordinator


def _raise(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="thermalsim.services.coordinator", description="Run the ThermalSim coordinator.")
    p.add_argument("--scenario", required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--endpoint", required=True, help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--result-json", help="write the run status here")
    p.add_argument("--log-level", default="INFO")
    p.add_argument("--stall-timeout", type=float, default=600.0,
                   help="abort when no service completes a tick for this long [s]")
    args = p.parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level.upper(), logging.INFO),
                        format="%(asctime)s coordinator %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _raise)
    try:
        sc = load_scenario(args.scenario)
        plan = build_plan(sc, args.run_id)
    except (ConfigError, ValueError) as exc:
        print(f"coordinator: {exc}", file=sys.stderr)
        return int(ExitCode.BAD_INPUT)
    try:
        with ZenohBus("router", args.endpoint) as bus:
            result = Coordinator(sc, args.run_id, bus, plan, progress=not args.no_progress,
                                 stall_timeout_s=args.stall_timeout).run()
    except KeyboardInterrupt as exc:
        logging.getLogger("thermalsim.coordinator").warning("interrupted (%s)", exc)
        return int(ExitCode.INTERRUPTED)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    logging.getLogger("thermalsim.coordinator").info("CPU %.2f s user + %.2f s system (router included)",
                                                     ru.ru_utime, ru.ru_stime)
    if args.result_json:
        with open(args.result_json, "w") as fh:
            json.dump({**result.__dict__, "cpu_s": ru.ru_utime + ru.ru_stime}, fh)
    if result.status != "complete":
        print(f"coordinator: run aborted: {result.reason}", file=sys.stderr)
        return int(ExitCode.FAULT)
    return int(ExitCode.OK)


if __name__ == "__main__":
    sys.exit(main())
