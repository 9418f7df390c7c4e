"""Shared fixtures: short scenarios written to tmp files (real bundled data, real services)."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import pytest

TEMPLATE = """
[run]
name = "{name}"
start_date = {date}
days = 1
duration_h = {hours}
seed = {seed}
season = "{season}"

[weather]
source = "{weather}"

[occupancy]
source = "bundled"
error_pct = {error}
pattern = {pattern}

[controller]
kind = "{controller}"

[spot]
enabled = {spot}
"""


@pytest.fixture
def make_scenario(tmp_path: Path) -> Callable[..., Path]:
    def make(name: str = "t", *, season: str = "winter", hours: float = 2.0, controller: str = "schedule",
             spot: bool = True, seed: int = 7, error: float = 0.0, pattern: int = 0, date: str | None = None) -> Path:
        weather = "kitchener-waterloo-2016-01" if season == "winter" else "chicago-ohare-tmy3"
        date = date or ("2016-01-15" if season == "winter" else "2016-07-15")
        text = TEMPLATE.format(name=name, date=date, hours=hours, seed=seed, season=season, weather=weather,
                               error=error, pattern=pattern, controller=controller, spot=str(spot).lower())
        p = tmp_path / f"{name}.toml"
        p.write_text(text)
        return p
    return make
