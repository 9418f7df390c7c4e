"""The scenario options the MPC controllers accept (``[controller.options]``), declared without
importing Pyomo so that ``thermalsim validate`` can check a scenario cheaply.

Each entry: option name -> one-line description with its default. ``controller.py`` reads
them; docs/mpc.md explains them.
"""
from __future__ import annotations

MPC_OPTIONS: dict[str, str] = {
    "horizon_steps": "MPC horizon in decision periods [the scenario's horizon_h]",
    "time_budget_s": "wall-clock SAFETY NET of one solve; firing is recorded (status 'wallclock-guard') [60 s]",
    "model_params": "PhysicalParams overrides for the controller's model only [{}]",
    "spot_devices": "'season' (fan in summer, heater in winter) or 'both' ['season']",
    "spot_only_occupied": "SPOT acts only at predicted-occupied steps [true]",
    "comfort_margin_k": "tighten the comfort band by this much [0.05 K]",
    "limit_margin_k": "tighten the 18..28 degC room limits by this much [0.01 K]",
    "occupant_heat_comfort": "'robust' (lower bound ignores occupant heat) or 'nominal' ['robust']",
    "penalty_comfort_kwh_per_k": "comfort-slack penalty [100 kWh/K]",
    "penalty_limits_kwh_per_k": "room-limit slack penalty [1000 kWh/K]",
    "scp_solver": "'lp' (LP assembled for HiGHS, warm basis, certified stops) or 'legacy' (the previous "
                  "Pyomo-persistent solver) ['lp']",
    "scp_assembly": "solver 'lp': 'numpy' (direct) or 'pyomo' (through the declared Pyomo model) ['numpy']",
    "scp_update": "solver 'legacy': 'direct' or 'pyomo' coefficient updates ['direct']",
    "scp_max_iter": "SCP iteration limit per decision [40]",
    "scp_max_lps": "solver 'lp': LP limit per decision, all kinds [100]",
    "lp_iteration_limit": "solver 'lp': simplex iteration limit per LP [20000]",
    "scp_polish_first": "exact fixed-flow LP at the start point first [true]",
}
