"""Instance format and the true-model evaluation."""
from __future__ import annotations

import json

import numpy as np
import pytest

from thermalsim.control.mpc.problem import MpcProblem, Plan, evaluate


def test_json_roundtrip(tmp_path, winter_midday) -> None:
    pb, _ = winter_midday
    pb.save(tmp_path / "x.json")
    back = MpcProblem.load(tmp_path / "x.json")
    assert back.to_json() == pb.to_json()


def test_unknown_field_rejected_by_name(winter_midday) -> None:
    pb, _ = winter_midday
    d = pb.to_json()
    d["bogus"] = 1
    with pytest.raises(ValueError, match="bogus"):
        MpcProblem.from_json(d)


def test_best_recirculation_is_no_worse_than_any_fixed_r(winter_midday) -> None:
    pb, warm = winter_midday
    best = evaluate(pb, warm).energy_kwh
    for r in (0.0, 0.4, 0.8):
        fixed = evaluate(pb, Plan(warm.flow_m3_s, warm.supply_temp_c, warm.heater_duty, recirc=np.full(pb.horizon, r)))
        assert best <= fixed.energy_kwh + 1e-9
