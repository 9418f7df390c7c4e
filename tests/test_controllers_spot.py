"""Schedule, reactive and SPOT rules on hand-made observations."""
from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from thermalsim.building import paper_building
from thermalsim.control.base import ControllerContext, Observation
from thermalsim.control.reactive import ReactiveController
from thermalsim.control.registry import make_controller
from thermalsim.physics.comfort import ComfortBand, linear_pmv
from thermalsim.physics.params import PAPER_PARAMS
from thermalsim.services.spot.core import SPOT_MARGIN_K, fan_speed, heater_duty


def ctx(season: str) -> ControllerContext:
    b = paper_building()
    return ControllerContext(building=b, season=season, comfort=tuple(ComfortBand.for_season(season) for _ in b.room_ids),
                             start=dt.datetime(2016, 1, 15), spot_enabled=False)


def obs(hour: float, t_oc: float = 21.0, occupied=(0, 0, 0, 0, 0), recent=None) -> Observation:
    n = 5
    t = np.full(n, t_oc)
    return Observation(tick=int(hour * 120), sim_time_s=int(hour * 3600),
                       local_time=dt.datetime(2016, 1, 15) + dt.timedelta(hours=hour), t_oc_c=t, t_un_c=t, t_base_c=t,
                       delta_k=np.zeros(n), occupied_now=np.array(occupied), occupied_recent=np.array(recent or occupied),
                       t_out_now_c=0.0, weather_forecast_c=np.zeros(144), occupancy_forecast=np.zeros((n, 144)),
                       spot_fan_m_s=np.zeros(n), spot_heater_duty=np.zeros(n))


@pytest.mark.parametrize("season, u", [("winter", 20.0), ("summer", 15.0)])
def test_paper_schedule(season, u):
    c = make_controller("schedule", ctx(season))
    on = c.decide(obs(9.0))
    assert on.supply_temp_c == u and on.recirc_fraction == 0.8
    np.testing.assert_allclose(on.room_flow_m3_s, 0.236)         # per room (paper §3.1)
    assert c.decide(obs(17.99)).room_flow_m3_s.sum() > 0
    assert c.decide(obs(18.0)).room_flow_m3_s.sum() == 0          # off 18:00-09:00
    assert c.decide(obs(8.9)).room_flow_m3_s.sum() == 0


def test_original_code_schedule_runs_24h():
    c = make_controller("schedule-original", ctx("winter"))
    for h in (0.0, 3.0, 12.0, 23.5):
        d = c.decide(obs(h))
        assert d.supply_temp_c == 30.0 and d.recirc_fraction == 0.8
        assert d.room_flow_m3_s.sum() == pytest.approx(0.05)       # per zone, split over 5 rooms


def test_reactive_serves_only_occupied_zone():
    c = ReactiveController(ctx("winter"))
    empty = c.decide(obs(12.0, t_oc=20.0))
    assert empty.room_flow_m3_s.sum() == 0.0                       # setback: nobody measured
    one = c.decide(obs(12.0, t_oc=20.0, occupied=(1, 0, 0, 0, 0)))
    assert one.room_flow_m3_s.sum() >= 0.236 - 1e-12               # zone minimum while occupied
    assert np.ptp(one.room_flow_m3_s) == 0                          # one VAV, equal split
    assert one.supply_temp_c == 30.0
    cold = c.decide(obs(12.0, t_oc=17.0, occupied=(1, 0, 0, 0, 0)))
    assert cold.room_flow_m3_s.sum() > one.room_flow_m3_s.sum()     # proportional on the error
    protect = c.decide(obs(3.0, t_oc=18.2))                         # empty but near the 18 degC limit
    assert protect.room_flow_m3_s.sum() > 0


def test_spot_fan_brings_pmv_to_target():
    band = ComfortBand.for_season("summer")
    assert fan_speed(24.0, band.pmv_high) == 0.0                   # inside the band: off
    v = fan_speed(26.0, band.pmv_high)
    target = band.pmv_high - 0.2466 * SPOT_MARGIN_K
    assert float(linear_pmv(26.0, v)) == pytest.approx(target, abs=1e-9)
    assert fan_speed(40.0, band.pmv_high) == pytest.approx(1.4075 / (2 * 0.581))   # saturates at the useful max


def test_spot_heater_duty_rule():
    p = PAPER_PARAMS
    # at the target with T_un such that the steady duty is 0.5: S_ss = (a (T_set - T_un) - Q_oc) / Q_he
    t_set = 21.0 + SPOT_MARGIN_K
    t_un = t_set - (0.5 * p.q_he_kw + p.q_oc_kw) / p.alpha_in_kw_k
    assert heater_duty(t_set, t_un, 21.0, alpha_in_kw_k=p.alpha_in_kw_k, q_oc_kw=p.q_oc_kw,
                       q_he_kw=p.q_he_kw) == pytest.approx(0.5)
    assert heater_duty(15.0, 15.0, 21.0, alpha_in_kw_k=p.alpha_in_kw_k, q_oc_kw=p.q_oc_kw, q_he_kw=p.q_he_kw) == 1.0
    assert heater_duty(23.0, 22.5, 21.0, alpha_in_kw_k=p.alpha_in_kw_k, q_oc_kw=p.q_oc_kw, q_he_kw=p.q_he_kw) == 0.0


def test_setback_schedule_holds_room_limits_outside_hours():
    c = make_controller("schedule-setback", ctx("winter"))
    assert c.decide(obs(3.0, t_oc=20.0)).room_flow_m3_s.sum() == 0.0        # warm enough: idle
    cold = c.decide(obs(3.0, t_oc=17.0))
    assert cold.supply_temp_c == 30.0 and cold.room_flow_m3_s.sum() > 0.236   # heats towards 18.5 degC
    day = c.decide(obs(10.0, t_oc=17.0))
    assert day.supply_temp_c == 20.0 and day.room_flow_m3_s.sum() == pytest.approx(5 * 0.236)  # paper values 09-18


def test_clip_unit_is_numpys_clip_bit_for_bit() -> None:
    """The SPOT heater duty's clip to [0, 1] equals float(np.clip(x, 0, 1)) for every float,
    signed zeros, infinities and NaN included (recordings are pinned byte for byte)."""
    import math

    import numpy as np

    from thermalsim.services.spot.core import clip_unit

    rng = np.random.default_rng(3)
    values = [-0.0, 0.0, 1.0, -1.0, 2.0, math.inf, -math.inf, 5e-324, -5e-324, 1.0 - 1e-16, 1.0 + 2e-16,
              *rng.normal(0.5, 1.0, 2000).tolist()]
    for x in values:
        want = float(np.clip(x, 0.0, 1.0))
        assert clip_unit(x).hex() == want.hex(), x
    assert math.isnan(clip_unit(math.nan)) and math.isnan(float(np.clip(math.nan, 0.0, 1.0)))


def test_the_float_fan_rule_is_the_numpy_one_bit_for_bit() -> None:
    """The agent's per-tick fan rule on Python floats (``fan_speed_value``) equals ``fan_speed``
    (Eq. 11 and ``fan_speed_for_effect`` on numpy) for every temperature: both seasons' bands,
    other margins, values around the switch-on point and the saturation, infinities and NaN."""
    import math

    import numpy as np

    from thermalsim.physics.comfort import P1, ComfortBand
    from thermalsim.services.spot.core import fan_speed, fan_speed_value

    rng = np.random.default_rng(5)
    for season in ("summer", "winter"):
        pmv_high = ComfortBand.for_season(season).pmv_high
        on_c = (pmv_high - P1 * 0.25 + 5.4668) / P1          # where the fan switches on
        temps = [-0.0, 0.0, on_c, math.nextafter(on_c, 0.0), math.nextafter(on_c, 99.0), on_c + 3.45, on_c + 3.46,
                 40.0, 1e308, -1e308, math.inf, -math.inf, *rng.normal(on_c, 2.0, 3000).tolist()]
        for margin in (0.25, 0.0, 1.0):
            for t in temps:
                want = fan_speed(t, pmv_high, margin)
                assert fan_speed_value(t, pmv_high, margin).hex() == want.hex(), (season, margin, t)
        assert sum(fan_speed_value(t, pmv_high) > 0.0 for t in temps) > 1000     # the fan ran, too
    got, want = fan_speed_value(math.nan, 0.5), fan_speed(math.nan, 0.5)
    assert math.isnan(got) and math.isnan(want)
