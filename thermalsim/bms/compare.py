"""A building run beside the simulated plant's run of the same scenario (docs/bms.md, "What
was tested"): the twin scenario and the figures the comparison states."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

#: tables of a building scenario its simulated twin leaves out (services table, pacing, point map)
BUILDING_ONLY_TABLES = ("services", "pacing", "bms")


def simulated_twin(text: str, name_suffix: str = "-sim") -> str:
    """The scenario text with the plant simulated: ``[services]``, ``[pacing]`` and ``[bms]``
    removed (everything else, ``plant.command_delay_ticks`` included, kept) and the run renamed."""
    out: list[str] = []
    skipping = False
    for line in text.splitlines():
        m = re.match(r"^\s*\[([A-Za-z_.]+)\]\s*(#.*)?$", line)
        if m:
            skipping = m.group(1).split(".")[0] in BUILDING_ONLY_TABLES
        if not skipping:
            out.append(line)
    body = "\n".join(out) + "\n"
    return re.sub(r'^(name\s*=\s*")([^"]*)(")', lambda g: f"{g.group(1)}{g.group(2)}{name_suffix}{g.group(3)}",
                  body, count=1, flags=re.M)


@dataclass(frozen=True)
class Comparison:
    energy_sim_kwh: float
    energy_bms_kwh: float
    discomfort_sim_pct: float
    discomfort_bms_pct: float
    discomfort_tol_sim_pct: float
    discomfort_tol_bms_pct: float
    max_t_room_diff_k: float
    ticks_power_differs: int          # ticks whose power differs by more than 1e-6 relative

    @property
    def energy_rel(self) -> float:
        return (self.energy_bms_kwh - self.energy_sim_kwh) / self.energy_sim_kwh if self.energy_sim_kwh else 0.0

    def lines(self) -> list[str]:
        return [f"energy      simulated plant {self.energy_sim_kwh:.3f} kWh, building {self.energy_bms_kwh:.3f} kWh "
                f"({100 * self.energy_rel:+.2f} %)",
                f"discomfort  simulated plant {self.discomfort_sim_pct:.2f} %, building {self.discomfort_bms_pct:.2f} % "
                f"(beyond 0.01 K: {self.discomfort_tol_sim_pct:.2f} % vs {self.discomfort_tol_bms_pct:.2f} %)",
                f"rooms       largest room-air difference {self.max_t_room_diff_k:.2e} K; power differs at "
                f"{self.ticks_power_differs} ticks"]


def compare(sim: Any, bms: Any, sim_kpis: dict, bms_kpis: dict) -> Comparison:
    """``sim`` and ``bms`` are RunData (thermalsim.recording.reader.load_run) of the same ticks."""
    n = min(sim.n_ticks, bms.n_ticks)
    ps, pb = np.asarray(sim.power_kw)[:n], np.asarray(bms.power_kw)[:n]
    differs = int(np.sum(np.abs(ps - pb) > 1e-6 * np.maximum(np.abs(ps), 1e-3)))
    dt = float(np.max(np.abs(np.asarray(sim.t_un_c)[:n] - np.asarray(bms.t_un_c)[:n]))) if n else 0.0
    return Comparison(float(sim_kpis["ener_tot_kwh"]), float(bms_kpis["ener_tot_kwh"]),
                      float(sim_kpis["disc_pct_pooled"]), float(bms_kpis["disc_pct_pooled"]),
                      float(sim_kpis["disc_pct_pooled_tol001"]), float(bms_kpis["disc_pct_pooled_tol001"]), dt, differs)
