"""``python -m thermalsim.services.coordinator``: the run's clock and Zenoh router."""
from __future__ import annotations

import argparse
import json
import logging
import signal
import sys

from thermalsim.runtime.bus import ZenohBus
from thermalsim.scenario import load_scenario
from thermalsim.services.coordinator.core import Coordinator


def _raise(signum, _frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="thermalsim.services.coordinator", description="Run the ThermalSim coordinator.")
    p.add_argument("--scenario", required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--endpoint", required=True, help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--result-json", help="write the run status here")
    p.add_argument("--log-level", default="INFO")
    args = p.parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level.upper(), logging.INFO),
                        format="%(asctime)s coordinator %(levelname)s %(message)s")
    signal.signal(signal.SIGTERM, _raise)
    sc = load_scenario(args.scenario)
    try:
        with ZenohBus("router", args.endpoint) as bus:
            result = Coordinator(sc, args.run_id, bus, progress=not args.no_progress).run()
    except KeyboardInterrupt as exc:
        logging.getLogger("thermalsim.coordinator").warning("interrupted (%s)", exc)
        return 130
    if args.result_json:
        with open(args.result_json, "w") as fh:
            json.dump(result.__dict__, fh)
    if result.status != "complete":
        print(f"coordinator: run aborted: {result.reason}", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
