"""Model-predictive HVAC control: NS-MPC and SPOT-aware SA-MPC (paper §3.3-3.4), Pyomo + HiGHS.

Modules: ``dynamics`` (exact 10-min map of the plant's 30-s Euler steps), ``problem`` (instance
format, JSON, evaluation on the nonlinear model), ``scp`` (sequential LP with trust region,
Pyomo model built once, persistent HiGHS), ``controller`` (the plug-in controllers),
``reference`` (the same NLP in CasADi + IPOPT, for tests/benchmarks), ``closedloop`` (a small
30-s plant loop for tests and benchmarks), ``instances`` (instance generation from the bundled
weather and occupancy data). See docs/mpc.md.
"""
from thermalsim.control.mpc.controller import MpcController, make_mpc_controller, problem_from_observation, shift_plan
from thermalsim.control.mpc.problem import Evaluation, MpcProblem, Plan, evaluate

__all__ = ["MpcController", "make_mpc_controller", "problem_from_observation", "shift_plan",
           "MpcProblem", "Plan", "Evaluation", "evaluate"]
