"""ThermalSim: building-HVAC co-simulation of occupancy prediction errors, MPC and personal
comfort systems (after Jain, Kalaimani, Keshav, Rosenberg, Energy Informatics 1:60, 2018)."""
from __future__ import annotations

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("thermalsim")
except _metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"
