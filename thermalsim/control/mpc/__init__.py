"""Model-predictive HVAC control: NS-MPC and SPOT-aware SA-MPC (paper §3.3-3.4), HiGHS LPs.

Modules: ``dynamics`` (exact 10-min map of the plant's 30-s Euler steps), ``problem`` (instance
format, JSON, evaluation on the nonlinear model), ``lp`` (the SCP subproblem assembled for
HiGHS), ``pyomo_model`` (the same LP declared in Pyomo), ``scp`` (sequential LP with trust region),
``scp_legacy`` (the previous solver, selectable), ``controller`` (the plug-in controllers),
``options`` (the accepted scenario options). See docs/mpc.md. The reference solvers (IPOPT,
do-mpc) and the instance tools live outside the package, in benchmarks/mpc_harness/.

Attributes are imported on first use: ``thermalsim validate`` imports ``options`` only.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "MpcController": "controller", "make_mpc_controller": "controller", "problem_from_observation": "controller",
    "shift_plan": "controller", "MpcProblem": "problem", "Plan": "problem", "Evaluation": "problem",
    "evaluate": "problem",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(f"thermalsim.control.mpc.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
