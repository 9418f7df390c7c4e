"""Shared fixtures of the MPC tests: recorded instances (tests/mpc/instances, see make_instances.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from thermalsim.control.mpc.problem import MpcProblem, Plan

INSTANCE_DIR = Path(__file__).parent / "instances"


def load_instance(name: str) -> tuple[MpcProblem, Plan | None]:
    pb = MpcProblem.load(INSTANCE_DIR / f"{name}.json")
    wp = pb.meta.get("warm_plan")
    warm = None if wp is None else Plan(np.array(wp["flow_m3_s"]), np.array(wp["supply_temp_c"]), np.array(wp["heater_duty"]))
    return pb, warm


@pytest.fixture(scope="session")
def winter_midday():
    return load_instance("winter-ns-1200-midday")
