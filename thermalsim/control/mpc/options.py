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
    "lp_row_margin_k": "solver 'lp': rows by need, comfort/limit rows farther than this from their bounds at the "
                       "linearisation point left out of the LP and checked after it (same optimum value); a number "
                       "[K] at every size (0: off), or 'auto': 1 K for problems of 10 rooms or more, off below "
                       "['auto']",
    "scp_polish_first": "exact fixed-flow LP at the start point first [true]",
    "scp_start_polish": "solver 'lp': when that start-point LP is solved: 'auto' (not at a decision started from the "
                        "previous decision's bases in winter or where those are repaired), 'always', or 'carried' (not "
                        "at any decision started from the previous decision's bases) ['auto']",
    "scp_skip_feasible_polish": "solver 'lp': no start-point LP when the warm start already meets every constraint of "
                                "the true model [false]",
    "scp_stop_on_reject": "solver 'lp': stop at the first rejected step whose predicted decrease was below "
                          "scp_reject_stop_factor x the stopping tolerance [false]",
    "scp_reject_stop_factor": "solver 'lp': see scp_stop_on_reject [3]",
    "scp_tol_rel": "solver 'lp': relative stopping tolerance on the predicted decrease (+ 1 Wh) [3e-5]",
    "scp_block_after_steps": "solver 'lp': move-blocking, flows and heater duty held per clock hour from this step of "
                             "the horizon on (block ends where their bounds change) [0: off]",
    "lp_repair_start_basis": "solver 'lp': make the shifted start basis of a decision's first LPs structurally sound "
                             "(one basic variable per row, fixed columns nonbasic, no empty rows) before HiGHS: "
                             "'heater' (when the SPOT heater is in the LP), 'always' or 'off' ['heater']",
    "lp_alien_start_basis": "solver 'lp': which start bases built from status codes HiGHS gets as alien (factorised "
                            "and completed in setBasis): 'unrepaired' (all but the shifted bases lp_repair_start_basis "
                            "made one-basic-variable-per-row), true (every one) or false (only those without one basic "
                            "variable per row) ['unrepaired']",
    "lp_carried_tr_simplex": "solver 'lp': simplex of a decision's first trust-region LP (started from the previous "
                             "decision's basis shifted): 'auto' (HiGHS's choice, primal from a primal-feasible start, "
                             "where the shifted bases are repaired; else dual), 'choose' or 'dual' ['auto']",
    "lp_polish_simplex": "solver 'lp': simplex of the fixed-flow LP, 'auto' (primal with the SPOT heater in the LP and "
                         "an unrepaired start basis, else dual), 'dual' or 'primal' ['auto']",
    "scp_cold_extra_starts": "solver 'lp': a decision without a warm plan or previous bases (a run's first) is solved "
                             "again from each [flow m^3/s, supply degC] constant plan of this list and the plan with the "
                             "lowest objective kept, e.g. [[0.5, 30.0]] [[]: off]",
    "lp_drop_free_rows": "solver 'lp': at a decision started from the previous decision's bases, hand HiGHS only the "
                         "rows with a finite bound (a free row, e.g. the comfort row of an unoccupied interval, "
                         "constrains nothing: the same LP optimum value): 'fan' (where the SPOT fan is in the LP), "
                         "'all' or 'off' ['fan']",
}

#: options whose value is one of a few names
MPC_OPTION_CHOICES: dict[str, tuple[str, ...]] = {
    "scp_solver": ("lp", "legacy"), "scp_assembly": ("numpy", "pyomo"), "scp_update": ("direct", "pyomo"),
    "spot_devices": ("season", "both"), "occupant_heat_comfort": ("robust", "nominal"),
    "lp_polish_simplex": ("auto", "dual", "primal"), "lp_repair_start_basis": ("heater", "always", "off"),
    "lp_carried_tr_simplex": ("auto", "choose", "dual"), "scp_start_polish": ("auto", "always", "carried"),
    "lp_drop_free_rows": ("fan", "all", "off"),
}
#: numeric options: (type, smallest allowed value)
MPC_OPTION_NUMBERS: dict[str, tuple[type, float]] = {
    "horizon_steps": (int, 1), "scp_max_iter": (int, 0), "scp_max_lps": (int, 1), "lp_iteration_limit": (int, 1),
    "time_budget_s": (float, 0.0), "comfort_margin_k": (float, 0.0), "limit_margin_k": (float, 0.0),
    "penalty_comfort_kwh_per_k": (float, 0.0), "penalty_limits_kwh_per_k": (float, 0.0),
    "scp_tol_rel": (float, 0.0), "scp_block_after_steps": (int, 0),
    "scp_reject_stop_factor": (float, 0.0),
}


def mpc_option_error(name: str, value: object) -> str | None:
    """Why ``value`` is not acceptable for MPC option ``name`` (None if it is): the scenario loader
    reports it with the file and the field before anything runs."""
    if name in MPC_OPTION_CHOICES and value not in MPC_OPTION_CHOICES[name]:
        return f"must be one of {list(MPC_OPTION_CHOICES[name])}, got {value!r}"
    if name in MPC_OPTION_NUMBERS:
        kind, smallest = MPC_OPTION_NUMBERS[name]
        ok_type = isinstance(value, int) if kind is int else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok_type:
            return f"must be {'an integer' if kind is int else 'a number'}, got {value!r}"
        if value < smallest:  # type: ignore[operator]   # a number: checked just above
            return f"must be >= {smallest}, got {value!r}"
    if name == "lp_alien_start_basis" and not (isinstance(value, bool) or value == "unrepaired"):
        return f"must be true, false or 'unrepaired', got {value!r}"
    if name in ("spot_only_occupied", "scp_polish_first", "scp_skip_feasible_polish", "scp_stop_on_reject") \
            and not isinstance(value, bool):
        return f"must be true or false, got {value!r}"
    if name == "scp_cold_extra_starts" and not (
            isinstance(value, list) and all(isinstance(p, list) and len(p) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in p) for p in value)):
        return f"must be a list of [flow m^3/s, supply degC] pairs, got {value!r}"
    if name == "lp_row_margin_k" and value != "auto":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"must be 'auto' or a number, got {value!r}"
        if value < 0.0:
            return f"must be >= 0.0, got {value!r}"
    if name == "model_params" and not isinstance(value, dict):
        return f"must be a table, got {value!r}"
    return None
