"""Shared fixtures of the MPC tests: recorded instances (tests/mpc/instances), read with the
benchmark harness (benchmarks/mpc_harness, not part of the installed package)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from mpc_harness import INSTANCE_DIR, load_instance  # noqa: E402,F401

__all__ = ["INSTANCE_DIR", "load_instance"]


@pytest.fixture(scope="session")
def winter_midday():
    return load_instance("winter-ns-1200-midday")
