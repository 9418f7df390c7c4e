"""Weather core: actual outdoor temperature every tick, forecast every decision period.

Actual: hourly observations linearly interpolated to each tick start (thermalsim.weather).
Forecast (every ``decision_period_ticks``): the mean over each decision interval (10 min) of what the
plant will see, for the controller's horizon, plus - with ``forecast_uncertainty`` other than
"none" - BOPTEST's AR(1) error (thermalsim.weather.forecast_error), seeded by scenario seed +
simulated time so a forecast does not depend on what came before. The whole window (run plus
the last forecast's horizon) is checked at start-up: a gap is an error naming the hours.
"""
from __future__ import annotations

import numpy as np

from thermalsim.protocols import WeatherActual, WeatherForecast
from thermalsim.protocols.codec import message_builder
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore
from thermalsim.runtime.declare import EVERY_TICK, Every, Output, ServiceSpec, service_spec
from thermalsim.scenario import TICK_S


class WeatherCore(ServiceCore):
    """A source: no inputs; the coordinator's grant alone paces it."""

    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        sc = ctx.scenario
        return service_spec(ctx.name, "weather", description="outdoor temperature and its forecast", outputs=(
            Output("weather/actual", WeatherActual, EVERY_TICK, phase="release",
                   description="outdoor temperature over [t_k, t_k + 30 s)"),
            Output("weather/forecast", WeatherForecast, Every(sc.decision_period_ticks), phase="release",
                   description="10-min means over the controller's horizon"),
        ))

    def __init__(self, ctx: ServiceContext, spec: ServiceSpec):
        from thermalsim.weather import bundled_weather, forecast_means, temperature_at_ticks

        super().__init__(ctx, spec)
        scenario = ctx.scenario
        self.sc = scenario
        self.weather = bundled_weather(scenario.weather_source)
        self.step_s = scenario.decision_period_ticks * TICK_S      # forecast interval = decision period
        horizon_s = scenario.horizon_steps * self.step_s
        self.actual_c = temperature_at_ticks(self.weather, scenario.sim_start, scenario.n_ticks, TICK_S,
                                             extra_s=horizon_s)
        self.actual_values_c: list[float] = self.actual_c.tolist()      # float(actual_c[k]) for every k
        per = scenario.decision_period_ticks
        n_steps = -(-scenario.n_ticks // per) + scenario.horizon_steps
        self._actual_msg = message_builder(WeatherActual)    # WeatherActual(...), without a setattr per field
        self.forecast_grid_c = forecast_means(self.weather, scenario.sim_start, n_steps, self.step_s, tick_s=TICK_S)

    def forecast(self, tick: int) -> np.ndarray:
        per = self.sc.decision_period_ticks
        if tick % per:
            raise ValueError(f"forecasts start on decision boundaries; tick {tick} is not")
        j = tick // per
        values = self.forecast_grid_c[j:j + self.sc.horizon_steps].copy()
        level = self.sc.forecast_uncertainty
        if level != "none":
            # BOPTEST: the error path is regenerated each hour, seeded by seed + the hour's time
            t_s = tick * TICK_S
            from thermalsim.weather.forecast_error import apply_forecast_error, forecast_error_rng

            rng = forecast_error_rng(self.sc.seed, t_s)
            values = apply_forecast_error(values, level, rng, step_s=self.step_s, start_offset_s=t_s % 3600)
        return values

    def release(self, tick: int) -> list[Outbound]:
        out: list[Outbound] = [("weather/actual", self._actual_msg(
            run_id=self.run_id, tick=tick, sim_time_s=tick * TICK_S, source=self.name,
            t_out_c=self.actual_values_c[tick]))]
        if tick % self.sc.decision_period_ticks == 0:
            hdr = self.header(tick)
            out.append(("weather/forecast", WeatherForecast(
                **hdr, step_s=self.step_s, t_out_c=tuple(self.forecast(tick).tolist()),   # float(x) of each
                uncertainty=self.sc.forecast_uncertainty)))
        return out
