"""Regenerate the recorded MPC instances in tests/mpc/instances/ (run: python tests/mpc/make_instances.py).

Each instance is the problem an MPC controller solved at one decision of a perfect-prediction
closed-loop day (thermalsim.control.mpc.closedloop) on the paper building, with the warm start
it used (its previous plan shifted) stored in meta["warm_plan"]. Winter: Kitchener-Waterloo
2016-01-05/06; summer: Chicago TMY3 July 15/16; occupancy: UCI weekdays (instances.py).
Also writes the closed-loop inputs (closedloop-inputs.json) used by the tests.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from thermalsim.building import paper_building
from thermalsim.control.mpc import make_mpc_controller
from thermalsim.control.mpc.closedloop import make_context, run_closed_loop
from thermalsim.control.mpc.instances import building_occupancy, summer_outdoor_c, winter_outdoor_c

HERE = Path(__file__).parent / "instances"
STEPS = {0: "0000-midnight", 42: "0700-before-arrival", 49: "0810-arrival-hold", 54: "0900-morning", 72: "1200-midday",
         75: "1230-midday-hold", 102: "1700-afternoon", 110: "1820-evening-hold", 126: "2100-evening"}
EMPTY_STEPS = {0: "0000-midnight-empty", 72: "1200-midday-empty"}


class Recorder:
    """Wraps an MPC controller and saves the problem (with its warm start) at chosen steps."""

    def __init__(self, ctrl, steps: dict[int, str], prefix: str):
        self.ctrl, self.steps, self.prefix, self.k = ctrl, steps, prefix, 0
        self.name = ctrl.name

    def decide(self, obs):
        d = self.ctrl.decide(obs)
        if self.k in self.steps:
            pb = self.ctrl.last_problem
            w = self.ctrl.last_warm
            if w is not None:
                pb.meta["warm_plan"] = {"flow_m3_s": np.asarray(w.flow_m3_s).tolist(),
                                        "supply_temp_c": np.asarray(w.supply_temp_c).tolist(),
                                        "heater_duty": np.asarray(w.heater_duty).tolist()}
            pb.name = f"{self.prefix}-{self.steps[self.k]}"
            pb.save(HERE / f"{pb.name}.json")
        self.k += 1
        return d


def main() -> None:
    HERE.mkdir(parents=True, exist_ok=True)
    b = paper_building()
    occ = building_occupancy(b.n_rooms)
    inputs = {"winter": winter_outdoor_c(5), "summer": summer_outdoor_c(15)}
    (HERE.parent / "closedloop-inputs.json").write_text(json.dumps(
        {"occupancy_10min": occ.tolist(), "t_out_10min": {k: v.tolist() for k, v in inputs.items()},
         "source": "winter: Kitchener-Waterloo 2016-01-05..06; summer: Chicago O'Hare TMY3 07-15..16; "
                   "occupancy: UCI occupancy detection weekdays, 10-min occupied-if-any"}), encoding="utf-8")
    for season, tex in inputs.items():
        for spot in (False, True):
            ctx = make_context(b, season, spot=spot)
            rec = Recorder(make_mpc_controller(ctx, spot), STEPS, f"{season}-{'sa' if spot else 'ns'}")
            r = run_closed_loop(ctx, rec, tex, occ, spot_rule=spot, n_steps=max(STEPS) + 1)
            print(season, spot, f"{r.energy_kwh:.2f} kWh", f"{r.wall_s:.1f} s")
        ctx = make_context(b, season, spot=False)
        empty = building_occupancy(b.n_rooms, empty=True)
        rec = Recorder(make_mpc_controller(ctx, False), EMPTY_STEPS, f"{season}-ns")
        run_closed_loop(ctx, rec, tex, empty, n_steps=max(EMPTY_STEPS) + 1)


if __name__ == "__main__":
    main()
