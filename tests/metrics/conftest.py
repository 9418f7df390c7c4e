"""Tiny hand-made RunData for the KPI tests (values chosen so the KPIs can be computed by hand)."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import pytest

from thermalsim.recording.rundata import RunData

P1, P4 = 0.2466, 5.4668  # copied from DESIGN.md §2 so the tests do not derive expectations from the code


def pmv_of(t_c: float) -> float:
    """Linear PMV in still air, by hand."""
    return P1 * t_c - P4


def build_run(t_oc_c, occupied, power_kw, *, tick_s: int = 30, band=(21.0, 23.0), fan=None,
              room_ids=None, metadata: dict[str, Any] | None = None, start_s: int = 0,
              breakdown=None) -> RunData:
    t_oc = np.asarray(t_oc_c, dtype=float)
    if t_oc.ndim == 1:
        t_oc = t_oc[:, None]
    n, nr = t_oc.shape
    occ = np.asarray(occupied, dtype=np.uint8).reshape(n, nr)
    p = np.asarray(power_kw, dtype=float)
    heating, cooling, fan_kw, spot = breakdown if breakdown is not None else (p, np.zeros(n), np.zeros(n), np.zeros(n))
    rooms = tuple(room_ids or [f"r{i + 1}" for i in range(nr)])
    return RunData(
        run_id="hand-made", metadata=metadata or {}, tick_s=tick_s, room_ids=rooms, start_date="2016-01-15",
        season="winter", pmv_low=np.full(nr, pmv_of(band[0])), pmv_high=np.full(nr, pmv_of(band[1])),
        t_low_c=np.full(nr, band[0]), t_high_c=np.full(nr, band[1]),
        sim_time_s=start_s + np.arange(n, dtype=np.int64) * tick_s, t_oc_c=t_oc, t_un_c=t_oc.copy(), occupied=occ,
        fan_speed_m_s=np.zeros((n, nr)) if fan is None else np.asarray(fan, dtype=float).reshape(n, nr),
        heater_duty=np.zeros((n, nr)), t_out_c=np.zeros(n), power_kw=p, heating_kw=np.asarray(heating, float),
        cooling_kw=np.asarray(cooling, float), fan_kw=np.asarray(fan_kw, float), spot_heater_kw=np.asarray(spot, float),
        supply_temp_c=np.full(n, 20.0), recirc_fraction=np.full(n, 0.8), room_flow_m3_s=np.zeros((n, nr)),
    )


@pytest.fixture
def make_run() -> Callable[..., RunData]:
    return build_run
