"""Sequential convex programming (SCP) for the MPC problem: one LP per step, solved by HiGHS.

The scheme is the one of docs/mpc.md §3 (trust region on the flows, acceptance on the TRUE model,
second-order correction, re-seating u where there is no flow, an exact fixed-flow "polish" LP
at the start and at the end). This module is its fast implementation:

* the LP is assembled directly (``lp.py``) in a pattern fixed per problem structure and handed to
  HiGHS in one ``passModel``; the Pyomo model of ``pyomo_model.py`` declares the same LP and can
  be selected instead (``ScpOptions.assembly = "pyomo"``; a test proves both give the same LP);
* warm bases: the first fixed-flow LP of a decision starts from the previous decision's last
  fixed-flow basis shifted one step with the plan (or, without one, from the basis read off the
  warm start's own LP point), every later LP from the basis of the LP before it of its kind;
* no LP whose answer is already known is solved: after a fixed-flow LP, the reduced costs of the
  flows bound the decrease any trust-region LP at that point could predict (LP duality, below);
  if that bound is below the stopping tolerance the scheme stops without the LP that would only
  have confirmed it. A final polish at flows that were just polished is skipped too;
* the true-model evaluation and linearisation are vectorised (``dynamics.py``, ``problem.py``),
  and the composed map of an iterate is computed once and reused for its linearisation.

Every limit that can change a result counts something: SCP iterations, LPs, simplex iterations
per LP. The wall-clock ``time_budget_s`` is only a safety net: if it fires, the result says so
(status "wallclock-guard") and the controller records it in the command's status.

The stopping certificate. Let f(V) be the optimal value of the LP linearised at the iterate with
the flows fixed to V (every other variable free within its bounds). f is convex, and for any
optimal dual y of the fixed-flow LP at V̄ the reduced costs d = -A_V' y of the flow columns give
f(V) >= f(V̄) + d (V - V̄) (Lagrangian bound). The trust-region LP minimises f over the box
|V - V̄| <= rho (with further restrictions on u and m), so its predicted decrease
merit - LP value is at most (merit - f(V̄)) + sum_i max(d_i (V̄_i - lo_i), d_i (V̄_i - hi_i), 0).
The flow columns' coefficients depend on the linearisation point (u re-seated where V = 0), so d
is computed with the columns of the iterate the trust-region LP would be built at; the rest of
the fixed-flow LP is the same there as long as the mixing-row signs agree, which is checked.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import highspy
import numpy as np

from thermalsim.control.mpc.dynamics import IntervalMap, interval_map, simulate
from thermalsim.control.mpc.lp import FAN_TANGENTS_M3_S, HighsLpArrays, LpLayout, LpNumbers
from thermalsim.control.mpc.problem import Evaluation, MpcProblem, Plan, StaticData, evaluate, static_data

GUARD_STATUS = "wallclock-guard"


@dataclass(frozen=True)
class ScpOptions:
    """Tuning and limits of the SCP scheme (docs/mpc.md §3). Every limit counts; none is a clock
    except ``time_budget_s``, the safety net."""

    max_iter: int = 40                 # SCP iterations (trust-region LPs) per solve
    max_lps: int = 100                 # LPs per solve, all kinds
    lp_iteration_limit: int = 20000    # simplex iterations per LP (HiGHS simplex_iteration_limit)
    radius_init: float = 0.125         # trust radius on V [m^3/s]; u and m get radius * u_scale (docs/mpc.md §3)
    radius_min: float = 1e-4
    radius_max: float = 4.0
    u_scale_k_per_m3_s: float = 20.0   # K of u / m per m^3/s of trust radius
    accept_ratio: float = 0.1
    good_ratio: float = 0.75
    # stop when the predicted decrease < tol_rel * |merit| + tol_abs. 3e-5 since the seventh round (was 1e-5):
    # 11 % less MPC CPU on paired closed-loop days, the 12 benchmark days within 0.5 % energy of the baseline
    # and no more discomfort (docs/mpc.md §5.8); 1e-4 moved SA summer 2016-07-20 further up
    tol_rel: float = 3e-5
    tol_abs: float = 1e-3              # [kWh] 1 Wh of a 24-h plan: below it a predicted decrease is noise
    time_budget_s: float = 60.0        # wall-clock SAFETY NET per solve [s]; firing is reported
    polish: bool = True                # exact fixed-flow LP at the end
    polish_first: bool = True          # exact fixed-flow LP at the start point
    # when that start LP is solved: "always"; "auto" = not at a decision that starts from the previous
    # decision's bases in winter (problem season "winter") or where those bases are repaired (the SPOT heater
    # in the LP): there the first trust-region LP re-optimises u and S with the flows (paired closed-loop
    # days: MPC CPU -33 % SA winter, -20 % NS winter; in summer NS took 7-29 % more LPs without it;
    # docs/mpc.md §5.8); a cold start (no previous decision, e.g. an instance file) keeps it; "carried" =
    # not at any decision that starts from the previous decision's bases
    start_polish: str = "auto"
    # skip that LP when the start point (a warm start) already meets every constraint of the true model
    # (no comfort or room-limit slack, admissible controls): its u and S are then only re-optimised by the
    # trust-region LP that follows, which moves them too (docs/mpc.md §3, measured effect there)
    skip_feasible_polish: bool = False
    # stop at the first rejected trust-region step whose predicted decrease was below
    # ``reject_stop_factor`` times the stopping tolerance (near the optimum the linear model's predicted
    # decrease is noise the true model does not confirm; shrinking the radius only confirms it)
    stop_on_reject: bool = False
    reject_stop_factor: float = 3.0    # 10: one benchmark day (SA summer 2016-07-20) +0.35 % energy; 3: unchanged
    soc_below_ratio: float = 0.75      # second-order correction when the ratio is below this
    soc: bool = True
    # skip a trust-region LP whose predicted decrease the fixed-flow LP's reduced costs already bound below the
    # tolerance; off: on closed-loop days it saved 0.03 LPs per decision and cost 2-3 % of the MPC's CPU
    certificate: bool = False
    assembly: str = "numpy"            # "numpy" (lp.py) | "pyomo" (pyomo_model.py, the declared model)
    warm_basis: bool = True            # first LP from the basis of the warm start's primal point
    fan_tangent_rows: bool = False     # fan power as rows of tangents (previous model) instead of its linearisation
    # LP kinds whose first LP starts from the previous decision's basis of that kind, shifted (HiGHS's own
    # basis, the fixed initial state nonbasic: LpLayout.shift_basis). Both kinds: on closed-loop days the
    # trust-region LP's carried basis cut NS simplex iterations 184 -> 34 per decision (with a basis read
    # off the values, and the initial state left basic, it had doubled SA's instead)
    carry_bases: tuple[str, ...] = ("polish", "tr")
    # simplex variant of the fixed-flow LP: "auto" = primal when the SPOT heater is in the LP and its
    # shifted start basis is not repaired (the unrepaired basis is often near-singular there and the dual
    # simplex failed on it: 1,646 -> 835 simplex iterations per decision with the primal), dual otherwise
    # (from a repaired basis the dual needs 175 against the primal's 243); "dual" | "primal"
    polish_simplex: str = "auto"
    # rows by need: comfort and room-limit rows farther than this from both bounds at the LP's
    # linearisation point are left out; the solution is checked against them and any it violates are
    # added and the LP solved again, so the optimum VALUE is the full LP's [K]; <= 0 hands HiGHS every
    # row; None = by size: ``row_margin_large_k`` for problems with at least ``row_margin_min_rooms``
    # rooms, off below. Off at 5 rooms: where the LP optimum is not unique HiGHS returns another optimal
    # vertex and the closed loop follows another path (a benchmark day +1.00 % energy at 3 K; docs/mpc.md
    # §3); at 20 and 50 rooms 1 K cuts the tiled decisions' median CPU by ~40 % and ~15 % (§5.10)
    lp_row_margin_k: float | None = None
    row_margin_large_k: float = 1.0
    row_margin_min_rooms: int = 10
    carry_true_basis: bool = True          # carry HiGHS's basis (else one read off the solution's values)
    # move-blocking: from this step of the horizon on, the flows (and the SPOT heater duty) are held
    # within each clock hour, except where their bounds change (occupancy); 0 = off (docs/mpc.md §3)
    block_after_steps: int = 0
    # make the shifted start basis of a decision's first LP of each kind structurally sound before HiGHS
    # sees it (LpLayout.repair_basis: fixed columns nonbasic, no empty rows, one basic variable per row):
    # "heater" = when the SPOT heater is in the LP (SA in winter: 357-499 -> 129-175 simplex iterations per
    # decision on the benchmark days, the same energy to the printed digits; docs/mpc.md §3, §5.5),
    # "always", "off"
    repair_basis: str = "heater"
    # which start bases built from status codes HiGHS gets as alien (it factorises and completes them in setBasis):
    # "unrepaired" = all but those made one-basic-variable-per-row by ``repair_basis`` (the repair is what makes
    # HiGHS's completion unnecessary; SA in winter since round 8: 91-123 -> 91-116 simplex iterations per
    # closed-loop decision, replayed SA winter days -5 to -10 % CPU, docs/mpc.md §5.9); True = every one (before
    # round 8); False = only those without exactly one basic variable per row (docs/mpc.md §5.6: moves three
    # summer days)
    alien_start_basis: bool | str = "unrepaired"
    # simplex of a decision's first trust-region LP, the one started from the previous decision's basis shifted:
    # "choose" = HiGHS's own choice (simplex_strategy 0: the primal simplex when that start basis is primal feasible,
    # else the dual), "dual", or "auto" = "choose" where the shifted start bases are repaired (SA in winter), else
    # "dual". From a repaired shifted basis the start is often primal feasible but dual infeasible in a few one-sided
    # rows (a binding comfort or room-limit row that should leave the active set), and the dual simplex then starts
    # with dual phase 1, which loses the primal feasibility: 63.7-76.2 -> 36.4-58.2 simplex iterations for that LP on
    # the three SA winter benchmark days (docs/mpc.md §5.7)
    carried_tr_simplex: str = "auto"
    # at a decision started from the previous decision's bases, hand HiGHS only the rows with a finite bound, without
    # the slack columns of the others (LpLayout.restrict): a free row (a comfort row of a predicted-unoccupied interval,
    # a hold row at a block start) constrains nothing and its slack enters no other row at a cost >= 0, so the LP and its
    # optimum value are the same (HiGHS may return another optimal vertex where it is not unique). "fan" = where the
    # SPOT fan is in the LP (SA in summer: its comfort rows are per interval, 1,992 of 2,880 of them free at a noon
    # decision, a third of all rows; HiGHS run() -31 to -49 % per replayed summer day), "all" (every structure; SA
    # in winter has only its 23 free hold rows and took 112 -> 157 simplex iterations per decision), "off". A cold
    # decision (no previous bases: a run's first, every recorded instance) always gets every row (docs/mpc.md §3,
    # §5.9)
    drop_free_rows: str = "fan"
    # a cold decision (no warm plan, no previous bases: a run's first) is solved once more from each of these
    # constant plans ((flow per channel [m^3/s], supply temperature [degC]), heater off) and the best plan kept. The
    # SCP is a local method and the closed loop stays in the local optimum its first decision finds (docs/mpc.md
    # §5.9: SA summer 2016-07-20 +1.14 % energy of the baseline from the cold start alone, +0.07 % with the extra
    # start ((0.5, 30.0),), at ~+0.3 s CPU per day); () = off
    cold_extra_starts: tuple[tuple[float, float], ...] = ()


@dataclass
class ScpResult:
    plan: Plan
    evaluation: Evaluation
    status: str                        # "ok" | "max-iter" | "lp-limit" | "wallclock-guard" | "solver-error: ..."
    iterations: int                    # trust-region steps taken
    lp_solves: int
    simplex_iterations: int
    wall_s: float
    cpu_s: float
    highs_s: float
    lps_skipped: int = 0               # LPs not solved because their answer was known (both kinds below)
    #: of those, trust-region LPs the stopping certificate made unnecessary; the rest are final polishes skipped
    #: because the last point already was that LP's answer or the stop showed it could gain < the tolerance
    lps_certified: int = 0
    highs_run_cpu_s: float = 0.0       # CPU time inside HiGHS's run() alone (diagnostics: the rest is Python)
    history: list[float] = field(default_factory=list)
    #: the basis of the last LP of each kind ("polish", "tr") as status codes of (columns, rows),
    #: the warm start of the next decision's first LP of that kind (``solve(..., previous_lp=...)``)
    lp_points: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: the decision's static data (comfort bounds, forecasts as arrays), for the controller's slack report
    static: StaticData | None = None

    @property
    def qp_solves(self) -> int:        # name of the previous solver's field (benchmarks compare both)
        return self.lp_solves


@dataclass
class Iterate:
    """A plan with its true-model states, mixing and the composed map at its flows."""

    v: np.ndarray                      # (nc, H) channel flows
    u: np.ndarray                      # (H,)
    s: np.ndarray                      # (n, H) heater duty
    t: np.ndarray                      # (n, H+1)
    d: np.ndarray                      # (n, H+1) Delta
    mx: np.ndarray                     # (H,) best mixed-air temperature for u
    ev: Evaluation
    interval: IntervalMap
    serial: int = 0                    # identifies the linearisation point (LPs at one iterate share a matrix)

    @property
    def merit(self) -> float:
        return self.ev.objective


@dataclass
class LpSolution:
    """One LP's result, in the full LP's column and row order (``LpLayout``) whatever rows HiGHS
    was given (rows by need). The primal values are read at once; duals and row activities only
    when asked for (reading a HiGHS solution vector into numpy costs ~0.1 ms per 1,000 entries),
    which is valid until the next LP on the same HiGHS instance."""

    ok: bool
    status: str
    objective: float
    col: np.ndarray
    simplex_iterations: int
    seconds: float
    numbers: LpNumbers
    _highs: Any = None                      # the instance that solved it (duals are read from it on demand)
    _generation: int = -1                   # that instance's LP count when this LP was solved
    _copied: Any = None                     # HiGHS's solution copied at solve time (duals needed later)
    _row_keep: np.ndarray | None = None     # rows HiGHS had (None: all)
    _col_keep: np.ndarray | None = None
    _row_value: np.ndarray | None = None    # full activities, if computed
    _lp: HighsLpArrays | None = None        # the full LP
    _layout: LpLayout | None = None

    def _solved(self) -> Any:
        """HiGHS's solution of this LP (copied out only when duals are asked for: ~0.3 ms)."""
        if self._copied is not None:
            return self._copied
        hs, generation = self._highs
        if generation[0] != self._generation:     # pragma: no cover - a solver bug, not an input error
            raise RuntimeError("LP duals asked for after another LP was solved on the same HiGHS instance")
        return hs.getSolution()

    @property
    def row_value(self) -> np.ndarray:
        if self._row_value is None:
            assert self._layout is not None and self._lp is not None   # set with _row_keep
            self._row_value = self._layout.activity(self._lp, self.col)
        return self._row_value

    @property
    def row_dual(self) -> np.ndarray:
        y = np.asarray(self._solved().row_dual)
        if self._row_keep is None:
            return y
        out = np.zeros(self._row_keep.size)        # a dropped row does not bind: dual 0
        out[self._row_keep] = y
        return out

    @property
    def col_dual(self) -> np.ndarray:
        d = np.asarray(self._solved().col_dual)
        if self._col_keep is None:
            return d
        assert self._lp is not None                # set with _col_keep
        out = self._lp.col_cost.copy()             # a dropped slack column enters only dropped rows
        out[self._col_keep] = d
        return out


class ScpSolver:
    """Builds the LP layout once for a problem structure and solves instances of it.

    Structure = rooms, horizon, channels, zones, SPOT devices, comfort mode; every number is
    per decision, so one solver serves every decision of a run."""

    def __init__(self, structure: MpcProblem, options: ScpOptions | None = None):
        self.opt = options or ScpOptions()
        if self.opt.assembly not in ("numpy", "pyomo"):
            raise ValueError(f"ScpOptions.assembly must be 'numpy' or 'pyomo', got {self.opt.assembly!r}")
        t0 = time.perf_counter()
        if self.opt.block_after_steps < 0:
            raise ValueError(f"ScpOptions.block_after_steps must be >= 0, got {self.opt.block_after_steps}")
        if self.opt.block_after_steps and self.opt.certificate:
            raise ValueError("ScpOptions: the stopping certificate does not support move-blocking")
        self.layout = LpLayout.for_problem(structure, fan_tangent_rows=self.opt.fan_tangent_rows,
                                           move_blocking=self.opt.block_after_steps > 0)
        self._pyomo = None
        if self.opt.assembly == "pyomo":
            from thermalsim.control.mpc.pyomo_model import PyomoLp
            self._pyomo = PyomoLp(structure, self.layout)
        # one HiGHS instance per LP kind, so that each keeps its own model and basis: a trust-region LP
        # re-solved at the same iterate (after a rejected step) is a bounds-only change there
        self.highs_by_kind = {kind: self._new_highs() for kind in ("polish", "tr")}
        if self.opt.polish_simplex not in ("auto", "dual", "primal"):
            raise ValueError(f"ScpOptions.polish_simplex must be 'auto', 'dual' or 'primal', got {self.opt.polish_simplex!r}")
        if self.opt.repair_basis not in ("heater", "always", "off"):
            raise ValueError(f"ScpOptions.repair_basis must be 'heater', 'always' or 'off', got {self.opt.repair_basis!r}")
        #: the shifted start bases of a decision's first LPs are repaired (LpLayout.repair_basis)
        self.repairs_basis = self.opt.repair_basis == "always" or (self.opt.repair_basis == "heater" and self.layout.heater)
        if self.opt.start_polish not in ("auto", "always", "carried"):
            raise ValueError(f"ScpOptions.start_polish must be 'auto', 'always' or 'carried', got {self.opt.start_polish!r}")
        if self.opt.carried_tr_simplex not in ("auto", "choose", "dual"):
            raise ValueError("ScpOptions.carried_tr_simplex must be 'auto', 'choose' or 'dual', "
                             f"got {self.opt.carried_tr_simplex!r}")
        if self.opt.alien_start_basis not in (True, False, "unrepaired"):
            raise ValueError("ScpOptions.alien_start_basis must be True, False or 'unrepaired', "
                             f"got {self.opt.alien_start_basis!r}")
        if self.opt.drop_free_rows not in ("fan", "all", "off"):
            raise ValueError(f"ScpOptions.drop_free_rows must be 'fan', 'all' or 'off', got {self.opt.drop_free_rows!r}")
        #: at a decision started from carried bases HiGHS gets only the rows with a finite bound (ScpOptions.drop_free_rows)
        self.drops_free_rows = self.opt.drop_free_rows == "all" or (self.opt.drop_free_rows == "fan" and self.layout.fan)
        #: a decision's first trust-region LP, from the carried basis, by HiGHS's choice of simplex (primal if feasible)
        self.choose_carried_tr = self.opt.carried_tr_simplex == "choose" or (self.opt.carried_tr_simplex == "auto"
                                                                             and self.repairs_basis)
        if self.opt.polish_simplex == "primal" or (self.opt.polish_simplex == "auto" and self.layout.heater
                                                   and not self.repairs_basis):
            self.highs_by_kind["polish"].setOptionValue("simplex_strategy", 4)       # primal simplex
        self.highs = self.highs_by_kind["tr"]
        # kind -> (iterate serial, its LP, the rows and columns HiGHS has of it, its result)
        self._loaded: dict[str, tuple[int, HighsLpArrays, np.ndarray, np.ndarray, LpSolution]] = {}
        self._loaded_cols: dict[int, np.ndarray] = {}                          # id(Highs) -> columns HiGHS has
        self._generation = {id(hs): [0] for hs in self.highs_by_kind.values()}  # LPs solved per instance
        self._serial = 0
        self._status_lut = np.array([highspy.HighsBasisStatus(i) for i in range(5)], dtype=object)
        self._continuous = np.zeros(self.layout.n_cols, dtype=np.int32)   # integrality: all continuous
        #: the rows-by-need margin this structure's LPs use [K] (0: every row; ``ScpOptions.lp_row_margin_k``)
        self.row_margin_k = row_margin_for(self.opt, structure.n_rooms)
        self.build_s = time.perf_counter() - t0
        self.trace: list | None = None
        self._numbers_memo: tuple[int, float | None, LpNumbers] | None = None
        self._run_cpu = 0.0
        self._comfort_of: StaticData | None = None       # the decision whose comfort-row numbers are in _comfort
        self._comfort: tuple = ()
        self._blocks_of: StaticData | None = None        # the decision whose move blocks are in _blocks
        self._hour_blocks_of: StaticData | None = None   # the decision whose u blocks are in _hour_blocks
        self._hour_blocks: HourBlocks | None = None
        self._blocks: tuple[np.ndarray, np.ndarray] = (np.zeros((0, 0), bool), np.zeros((0, 0), bool))
        self.slack_basis_retries = 0      # LPs re-solved from the slack basis after numerical trouble (diagnostics)
        self.alien_bases = 0              # start bases passed to HiGHS as alien (diagnostics)

    def _new_highs(self) -> highspy.Highs:
        hs = highspy.Highs()
        hs.setOptionValue("output_flag", False)
        hs.setOptionValue("presolve", "off")
        # Devex pricing: the dual steepest-edge weights would be recomputed from scratch for every
        # new LP (nearly every LP here is a new matrix); Devex starts cheaply.
        hs.setOptionValue("simplex_dual_edge_weight_strategy", 1)
        hs.setOptionValue("simplex_iteration_limit", int(self.opt.lp_iteration_limit))
        # no scaling: the LP is well scaled by construction (K, m^3/s, kWh), and HiGHS would otherwise
        # rescale every new matrix (~30 % of a warm re-solve here)
        hs.setOptionValue("simplex_scale_strategy", 0)
        return hs

    def skips_carried_start_polish(self, pb: MpcProblem) -> bool:
        """Whether a decision of ``pb`` that starts from the previous decision's bases has no start-point LP
        (``ScpOptions.start_polish``)."""
        mode = self.opt.start_polish
        return mode == "carried" or (mode == "auto" and (pb.season == "winter" or self.repairs_basis))

    def matches(self, problem: MpcProblem) -> bool:
        return self.layout.matches(problem)

    # ------------------------------------------------------------------ iterates
    def _iterate(self, pb: MpcProblem, sd: StaticData, v: np.ndarray, u: np.ndarray, s: np.ndarray,
                 reseat_u: bool = True, interval: IntervalMap | None = None) -> Iterate:
        """The iterate of controls (v, u, s) on the true model; ``interval``: the composed map at these
        flows if already known (a fixed-flow LP's result has the flows of its linearisation point)."""
        v = np.asarray(v, float)
        if interval is None:
            v_room = v[sd.room_channel] * sd.room_share[:, None]
            interval = interval_map(v_room, sd.t_out_c[None, :], sd.occ, sd.params, n_sub=pb.n_sub, tau_s=pb.tau_s,
                                    single_region=pb.single_region, flow_free=sd.flow_free)
        mp = interval
        u = np.asarray(u, float)
        s = np.asarray(s, float)
        t0, d0 = np.asarray(pb.t0_c, float), np.asarray(pb.delta0_k, float)
        states = simulate(t0, d0, None, u, s, sd.t_out_c, sd.occ, sd.params, n_sub=pb.n_sub, tau_s=pb.tau_s,  # type: ignore[arg-type]  # flows come with `interval`
                          single_region=pb.single_region, interval=mp)
        if reseat_u:
            if self._hour_blocks_of is not sd:          # decision data: formed once per decision
                self._hour_blocks, self._hour_blocks_of = hour_blocks(pb, sd), sd
            u_new = free_u_where_no_flow(pb, sd, v, u, s, mp, t_c=states[0], blocks=self._hour_blocks)
            # u enters the states only through g_u, which is exactly 0 where no flow: re-simulate only
            # if a re-seated interval carries a (tiny) flow
            if u_new is not u and np.any(v.sum(axis=0)[u_new != u] != 0.0):
                states = simulate(t0, d0, None, u_new, s, sd.t_out_c, sd.occ, sd.params, n_sub=pb.n_sub,  # type: ignore[arg-type]  # flows come with `interval`
                                  tau_s=pb.tau_s, single_region=pb.single_region, interval=mp)
            u = u_new
        ev = evaluate(pb, Plan(v, u, s), static=sd, interval=mp, states=states)
        self._serial += 1
        assert ev.mixed_air_c is not None          # the true model always reports mixed air
        return Iterate(v=v, u=u, s=s, t=ev.t_c, d=ev.delta_k, mx=ev.mixed_air_c, ev=ev, interval=mp,
                       serial=self._serial)

    def _start(self, pb: MpcProblem, sd: StaticData, warm: Plan | None) -> Iterate:
        if warm is None:
            v = np.clip(np.full_like(sd.flow_lo, 0.05), sd.flow_lo, sd.flow_hi)
            u = np.full(pb.horizon, 22.0 if pb.u_hold_c is None else pb.u_hold_c)
            return self._iterate(pb, sd, v, u, np.zeros((pb.n_rooms, pb.horizon)))
        v = np.clip(np.asarray(warm.flow_m3_s, float), sd.flow_lo, sd.flow_hi)
        u = np.clip(np.asarray(warm.supply_temp_c, float), pb.supply_temp_min_c, pb.supply_temp_max_c).copy()
        if pb.u_hold_c is not None:
            u[0] = pb.u_hold_c
        for k in range(1, pb.horizon):
            if not sd.new_block[k]:
                u[k] = u[k - 1]
        s = np.clip(np.asarray(warm.heater_duty, float), 0.0, sd.heater_ub)
        if self.layout.move_blocking:
            v_free, s_free = self.blocks(sd)
            v, s = block_mean(v, v_free), block_mean(s, s_free)
        return self._iterate(pb, sd, v, u, s)

    def blocks(self, sd: StaticData) -> tuple[np.ndarray, np.ndarray]:
        """Move blocks of this decision (memoised): (channels, H-1) and (rooms, H-1), True where step
        k = 1..H-1 may differ from step k-1."""
        if self._blocks_of is not sd:
            self._blocks = move_blocks(sd, self.opt.block_after_steps)
            self._blocks_of = sd
        return self._blocks

    # ------------------------------------------------------------------ LP numbers
    def numbers(self, pb: MpcProblem, sd: StaticData, it: Iterate, radius: float | None) -> LpNumbers:
        """Every number of the LP linearised at ``it``: trust region ``radius`` [m^3/s], or the
        fixed-flow (polish) LP for ``radius=None``."""
        memo = self._numbers_memo
        if memo is not None and memo[0] == it.serial and memo[1] == radius:
            return memo[2]            # the certificate and the trust-region LP at one iterate share them
        x = self._numbers(pb, sd, it, radius)
        self._numbers_memo = (it.serial, radius, x)
        return x

    def _numbers(self, pb: MpcProblem, sd: StaticData, it: Iterate, radius: float | None) -> LpNumbers:
        lay = self.layout
        n, h = pb.n_rooms, pb.horizon
        mp = it.interval
        tb, db = it.t[:, :-1], it.d[:, :-1]
        d_dv = mp.d_phi * tb + mp.d_psi * db + mp.d_g_u * it.u[None, :] + mp.d_g_s * it.s + mp.d_c   # dT_{k+1}/dv_room
        g_v = d_dv * sd.room_share[:, None]
        delta0 = sd.delta_free_k
        rhs = mp.c - g_v * it.v[sd.room_channel] + mp.psi * delta0[:, :-1]
        sig = mixing_sign(it, sd)
        v_tot = it.v.sum(axis=0)
        u_lo = np.full(h, pb.supply_temp_min_c)
        u_hi = np.full(h, pb.supply_temp_max_c)
        if pb.u_hold_c is not None:
            u_lo[0] = u_hi[0] = pb.u_hold_c
        m_lo, m_hi = np.full(h, -60.0), np.full(h, 60.0)
        if radius is None:
            v_lo = v_hi = it.v.copy()
        else:
            v_lo = np.maximum(sd.flow_lo, it.v - radius)
            v_hi = np.minimum(sd.flow_hi, it.v + radius)
            # u and m enter linearly for fixed V: their model error is only (V - V̄)(u - ū)
            du = radius * self.opt.u_scale_k_per_m3_s
            u_lo = np.maximum(u_lo, it.u - du)
            u_hi = np.minimum(u_hi, it.u + du)
            m_lo, m_hi = it.mx - du, it.mx + du
        hold_free = sd.new_block[1:]
        hold_lo = np.where(hold_free, -np.inf, 0.0)
        hold_hi = np.where(hold_free, np.inf, 0.0)
        zlo, zhi = [], []
        for z in lay.multi_zones:
            zlo.append(pb.zone_min_flow_occupied_m3_s[z] * sd.zone_occupied[z])
            zhi.append(np.full(h, pb.zone_max_flow_m3_s[z]))
        v_tan = np.empty((h, len(FAN_TANGENTS_M3_S) + 1))
        v_tan[:, :-1] = FAN_TANGENTS_M3_S
        v_tan[:, -1] = v_tot
        if self._comfort_of is not sd:      # the comfort and limit rows' numbers depend on the decision only
            limit_lo = pb.room_temp_min_c + np.maximum(0.0, -delta0[:, 1:])
            limit_hi = pb.room_temp_max_c - np.maximum(0.0, delta0[:, 1:])
            self._comfort = (limit_lo, limit_hi, comfort_rows(lay, sd, limit_lo, limit_hi,
                                                              penalty_comfort=pb.penalty_comfort_kwh_per_k,
                                                              penalty_limits=pb.penalty_limits_kwh_per_k))
            self._comfort_of = sd
        limit_lo, limit_hi, comfort = self._comfort
        if lay.move_blocking:
            v_free, s_free = self.blocks(sd)
            comfort = dict(comfort, vhold_lo=np.where(v_free, -np.inf, 0.0), vhold_hi=np.where(v_free, np.inf, 0.0),
                           shold_lo=np.where(s_free, -np.inf, 0.0), shold_hi=np.where(s_free, np.inf, 0.0))
        return LpNumbers(
            phi=mp.phi, psi=mp.psi, g_u=mp.g_u, g_s=mp.g_s, g_v=g_v, rhs_dyn=rhs, b_n=mp.b_n, l_s=mp.l_s,
            t0_c=np.asarray(pb.t0_c, float), v_lo=v_lo, v_hi=v_hi, u_lo=u_lo, u_hi=u_hi, m_lo=m_lo, m_hi=m_hi,
            hold_lo=hold_lo, hold_hi=hold_hi, sig=sig, t_out_c=sd.t_out_c, r_min=pb.recirc_min, r_max=pb.recirc_max,
            v_bar_total=v_tot, du_bar=it.u - it.mx, g_heat=pb.ahu_rho_sigma / pb.eta_heating,
            g_cool=pb.ahu_rho_sigma / pb.eta_cooling, k_fan=pb.k_fan_kw_s2_m6, v_tangent=v_tan,
            zone_lo=np.array(zlo).reshape(-1, h), zone_hi=np.array(zhi).reshape(-1, h),
            heater_ub=sd.heater_ub, fan_ub=sd.fan_ub, limit_lo=limit_lo, limit_hi=limit_hi, **comfort,
            dt_h=pb.dt_h, q_he_kw=sd.q_he_kw, penalty_comfort=pb.penalty_comfort_kwh_per_k,
            penalty_limits=pb.penalty_limits_kwh_per_k,
        )

    def lp_arrays(self, x: LpNumbers) -> HighsLpArrays:
        """The LP for these numbers, from the selected assembly path."""
        if self._pyomo is not None:
            return self._pyomo.lp_arrays(x)
        return self.layout.assemble(x)

    # ------------------------------------------------------------------ LP solve
    def _near_rows(self, lp: HighsLpArrays, act: np.ndarray) -> np.ndarray:
        """Rows HiGHS gets for an LP whose rows have activities ``act`` at its linearisation point:
        every row except the comfort and room-limit rows farther than ``lp_row_margin_k`` from both
        of their bounds there (docs/mpc.md §3, rows by need)."""
        margin = self.row_margin_k
        lay = self.layout
        if margin <= 0.0:
            return np.ones(lay.n_rows, dtype=bool)
        with np.errstate(invalid="ignore"):
            near = (act - lp.row_lower <= margin) | (lp.row_upper - act <= margin)
        assert lay.droppable_rows is not None
        return near | ~lay.droppable_rows

    def _full_status(self, hs: highspy.Highs, lp: HighsLpArrays, row_keep: np.ndarray, col_keep: np.ndarray,
                     col: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Status codes of the full LP ``lp`` from the basis in ``hs`` of that LP restricted to
        ``row_keep``/``col_keep``, whose solution has the column values ``col`` and row activities
        ``act``: HiGHS's basic variables basic, every nonbasic one at its nearer bound, dropped rows
        basic (they do not bind), dropped slack columns at their lower bound 0. (Reading HiGHS's basic
        variables costs ~0.1 ms; its basis status lists cost ~1 ms per 10,000 entries to convert.)"""
        basic = np.asarray(hs.getBasicVariables()[1], dtype=np.int64)  # type: ignore[attr-defined]  # present in highspy, absent from its stubs
        cs = _nonbasic_status(col, lp.col_lower, lp.col_upper)
        rs = _nonbasic_status(act, lp.row_lower, lp.row_upper)
        cs[~col_keep] = 0
        rs[~row_keep] = 1
        cs[np.flatnonzero(col_keep)[basic[basic >= 0]]] = 1
        rs[np.flatnonzero(row_keep)[-1 - basic[basic < 0]]] = 1
        return cs, rs

    def _run_highs(self, hs: highspy.Highs) -> tuple[Any, Any]:
        """Run HiGHS on the model it holds; its CPU time counts to ``highs_run_cpu_s``; returns
        (model status, info)."""
        c_run = time.process_time()
        hs.run()
        self._run_cpu += time.process_time() - c_run
        return hs.getModelStatus(), hs.getInfo()

    def _solve_lp(self, hs: highspy.Highs, lp: HighsLpArrays, row_keep: np.ndarray, x: LpNumbers,
                  basis: object | tuple[np.ndarray, np.ndarray] | None, *, bounds_only: bool = False,
                  keep_duals: bool = False, repaired: bool = False) -> tuple[LpSolution, np.ndarray, np.ndarray]:
        """Solve ``lp`` with the rows ``row_keep`` in ``hs`` from ``basis`` (a HiGHS basis of that
        restricted LP, full status codes, or None: the slack basis, or with ``bounds_only`` the basis
        in ``hs``, whose model is ``lp`` at the same rows but for the flow, u and m bounds);
        ``repaired``: the status codes are a basis made sound by ``LpLayout.repair_basis``.

        Rows by need: if the solution violates a dropped row (by more than 1e-9), that row and every
        dropped row within the margin at the solution are added and the LP is solved again from the
        basis reached (counted in the LP's simplex iterations); so the result is always an optimum of
        the full LP. Returns the solution and the rows and columns HiGHS had at the end."""
        t0 = time.perf_counter()
        lay = self.layout
        its = 0
        col_keep = np.ones(lay.n_cols, dtype=bool)
        while True:
            if bounds_only:
                col_pos = np.cumsum(self._loaded_cols[id(hs)]) - 1
                col_keep = self._loaded_cols[id(hs)]
                for name, lo, hi in (("V", x.v_lo, x.v_hi), ("u", x.u_lo, x.u_hi), ("m", x.m_lo, x.m_hi)):
                    idx = col_pos[lay.cols[name].ravel()].astype(np.int32)
                    hs.changeColsBounds(idx.size, idx, np.ascontiguousarray(lo, float).ravel(),
                                        np.ascontiguousarray(hi, float).ravel())
            else:
                if row_keep.all():
                    col_keep, sub = np.ones(lay.n_cols, dtype=bool), lp
                else:
                    col_keep, sub = lay.restrict(lp, row_keep)
                hs.passModel(sub.col_cost.size, sub.row_lower.size, int(sub.a_index.size), 1, 1, sub.offset,
                             sub.col_cost, sub.col_lower, sub.col_upper, sub.row_lower, sub.row_upper,
                             sub.a_start, sub.a_index, sub.a_value, self._continuous[:sub.col_cost.size])
                if isinstance(basis, tuple):
                    basis = self._basis(basis[0][col_keep], basis[1][row_keep], repaired=repaired)
                if basis is not None:
                    hs.setBasis(basis)  # type: ignore[call-overload]  # a HighsBasis, or a status pair handled above
                self._loaded_cols[id(hs)] = col_keep
            st, info = self._run_highs(hs)
            its += int(info.simplex_iteration_count)
            ok = st == highspy.HighsModelStatus.kOptimal
            if not ok:
                # numerical trouble from the start basis: solve once more from the slack basis
                self.slack_basis_retries += 1
                hs.clearSolver()
                st, info = self._run_highs(hs)
                its += int(info.simplex_iteration_count)
                ok = st == highspy.HighsModelStatus.kOptimal
            if not ok:
                return LpSolution(False, str(st), np.inf, np.zeros(0), its, time.perf_counter() - t0, x), row_keep, col_keep
            generation = self._generation.setdefault(id(hs), [0])
            generation[0] += 1
            duals = hs.getSolution() if keep_duals else None
            col = np.zeros(lay.n_cols)
            col[col_keep] = np.fromiter(hs.allVariableValues(), dtype=float, count=int(col_keep.sum()))
            if row_keep.all():
                res = LpSolution(True, str(st), float(info.objective_function_value), col, its, 0.0, x,
                                 _highs=(hs, generation), _generation=generation[0], _lp=lp, _layout=lay,
                                 _copied=duals)
                break
            if not (np.isfinite(lp.row_lower[~row_keep]).any() or np.isfinite(lp.row_upper[~row_keep]).any()):
                # only free rows were left out: nothing to check, the activities are read when asked for
                res = LpSolution(True, str(st), float(info.objective_function_value), col, its, 0.0, x,
                                 _highs=(hs, generation), _generation=generation[0], _copied=duals, _row_keep=row_keep,
                                 _col_keep=col_keep, _lp=lp, _layout=lay)
                break
            act = lay.droppable_activity(lp, col)          # the rows left out are droppable ones
            with np.errstate(invalid="ignore"):
                violated = ~row_keep & ((act < lp.row_lower - 1e-9) | (act > lp.row_upper + 1e-9))
            if not violated.any():
                res = LpSolution(True, str(st), float(info.objective_function_value), col, its, 0.0, x,
                                 _highs=(hs, generation), _generation=generation[0], _copied=duals, _row_keep=row_keep, _col_keep=col_keep, _lp=lp, _layout=lay)
                break
            act = lay.activity(lp, col)                    # every row's status is read off the solution
            basis = self._full_status(hs, lp, row_keep, col_keep, col, act)
            row_keep = row_keep | violated | self._near_rows(lp, act)
            bounds_only = False
        res.seconds = time.perf_counter() - t0
        return res, row_keep, col_keep

    def _basis(self, col_status: np.ndarray, row_status: np.ndarray, repaired: bool = False) -> object:
        """A start basis from status codes (``_status``, a shifted or repaired basis).

        A basis without exactly one basic variable per row (a basis read off a point where it is
        degenerate, most shifted ones) is passed as *alien*: HiGHS's setBasis then factorises its
        basic columns (accommodateAlienBasis), completes it with slacks and drops dependent columns.
        A basis with the right count is passed as it is where ``ScpOptions.alien_start_basis`` allows
        it (default "unrepaired": a basis ``repair_basis`` made sound, ``repaired``; False: every
        such basis): for a nonsingular one the alien treatment returns the same statuses (HiGHS marks
        it ``was_alien``, which only its log reads), so only that factorisation (~1 ms of a 4-ms SA
        winter LP) is saved; a singular one is repaired by HiGHS's INVERT instead, which may take
        another simplex path (docs/mpc.md §5.6, §5.9)."""
        b = highspy.HighsBasis()
        lut = self._status_lut
        b.col_status = lut[col_status].tolist()
        b.row_status = lut[row_status].tolist()
        b.valid = True
        n_basic = int(np.count_nonzero(col_status == 1) + np.count_nonzero(row_status == 1))
        mode = self.opt.alien_start_basis
        b.alien = n_basic != row_status.size or mode is True or (mode == "unrepaired" and not repaired)
        self.alien_bases += int(b.alien)
        return b

    def _certificate(self, pb: MpcProblem, sd: StaticData, it: Iterate, lp: LpSolution, radius: float) -> float | None:
        """Upper bound on the decrease the trust-region LP at ``it`` (radius ``radius``) could predict,
        from the duals of the fixed-flow LP ``lp`` at the same flows; None if it does not apply."""
        if not (self.opt.certificate and lp.ok):
            return None
        x = self.numbers(pb, sd, it, radius)
        if not np.array_equal(x.sig, lp.numbers.sig):
            return None
        rows, pos, val = self.layout.v_column_entries(x)
        d = -np.bincount(pos, weights=val * lp.row_dual[rows], minlength=it.v.size).reshape(it.v.shape)
        gain = np.maximum.reduce([d * (it.v - x.v_lo), d * (it.v - x.v_hi), np.zeros_like(d)])
        return max(0.0, it.merit - lp.objective) + float(gain.sum())

    # ------------------------------------------------------------------ solve
    def solve(self, pb: MpcProblem, warm: Plan | None = None,
              previous_lp: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> ScpResult:
        """Solve one instance; ``warm`` is the initial iterate (e.g. the previous plan shifted).

        ``previous_lp``: the ``lp_points`` of the previous decision's result, when ``warm`` is that
        decision's plan shifted by one step; the first LP of each kind then starts from the basis
        of the same LP of the previous decision, shifted with the plan.

        A cold decision (neither) is solved once more from each of ``ScpOptions.cold_extra_starts`` and the
        plan with the lowest true objective is kept (the first on a tie); its counts are those of all the
        solves (docs/mpc.md §5.9)."""
        t_start, c_start = time.perf_counter(), time.process_time()
        res = self._solve_once(pb, warm, previous_lp)
        if warm is not None or previous_lp or not self.opt.cold_extra_starts:
            return res
        best, runs = res, [res]
        for flow_m3_s, supply_c in self.opt.cold_extra_starts:
            start = Plan(np.full((len(pb.channel_rooms), pb.horizon), float(flow_m3_s)),
                         np.full(pb.horizon, float(supply_c)), np.zeros((pb.n_rooms, pb.horizon)))
            other = self._solve_once(pb, start, None)
            runs.append(other)
            if other.evaluation.objective < best.evaluation.objective:
                best = other
        return replace(best, iterations=sum(r.iterations for r in runs), lp_solves=sum(r.lp_solves for r in runs),
                       simplex_iterations=sum(r.simplex_iterations for r in runs),
                       highs_run_cpu_s=sum(r.highs_run_cpu_s for r in runs),
                       wall_s=time.perf_counter() - t_start, cpu_s=time.process_time() - c_start)

    def _solve_once(self, pb: MpcProblem, warm: Plan | None,
                    previous_lp: dict[str, tuple[np.ndarray, np.ndarray]] | None) -> ScpResult:
        """One SCP run from ``warm`` (``solve``)."""
        if not self.matches(pb):
            raise ValueError("problem structure differs from the one this solver was built for")
        o = self.opt
        t_start, c_start = time.perf_counter(), time.process_time()
        sd = static_data(pb)
        it = self._start(pb, sd, warm)
        history = [it.merit]
        n_lp = n_simplex = n_skipped = n_certified = 0
        highs_s = 0.0
        self._run_cpu = 0.0
        bases: dict[str, bool] = {}                  # LP kinds solved in this solve (their instance holds the basis)
        # the last LP solved: (Highs, LP, rows, columns, result); its basis is read from that instance only when
        # another kind starts from it (no LP has been solved since, so the instance still holds it)
        last_basis: tuple | None = None
        carried = {k: self.layout.shift_basis(*v) for k, v in (previous_lp or {}).items()} if o.warm_basis else {}
        drop_free = self.drops_free_rows and bool(carried)    # free rows left out (not at a cold decision)
        last_lp: dict[str, tuple[LpSolution, HighsLpArrays]] = {}   # last LP of each carried kind
        status = "max-iter"
        radius = o.radius_init
        last_polish: LpSolution | None = None      # fixed-flow LP whose flows are it.v, if any
        polish_known = False                         # the final polish cannot gain more than the tolerance
        k_it = 0

        def tol() -> float:
            return o.tol_rel * abs(it.merit) + o.tol_abs

        def guard() -> str | None:
            if time.perf_counter() - t_start > o.time_budget_s:
                return GUARD_STATUS
            if n_lp >= o.max_lps:
                return "lp-limit"
            return None

        def run(x: LpNumbers, kind: str, at: Iterate) -> LpSolution:
            """Solve one LP of ``kind`` ("polish": flows fixed, "tr": trust region) linearised at ``at``,
            from the best start: the last basis of that kind in this solve, else the previous
            decision's LP of that kind shifted, else the last basis of any kind, else the basis of the
            iterate's own point. At the iterate already loaded, only the bounds change. HiGHS gets the
            rows near their bounds at the iterate, and every row the start basis had (rows by need)."""
            nonlocal n_lp, n_simplex, highs_s, last_basis
            hs = self.highs_by_kind[kind]
            loaded = self._loaded.get(kind)
            c0 = time.process_time()
            bounds_only = loaded is not None and loaded[0] == at.serial and kind in bases
            from_carried = False                            # started from the previous decision's basis, shifted
            if bounds_only:
                assert loaded is not None
                lp, keep = loaded[1], loaded[2]
                c = self.layout.cols
                for name, lo, hi in (("V", x.v_lo, x.v_hi), ("u", x.u_lo, x.u_hi), ("m", x.m_lo, x.m_hi)):
                    lp.col_lower[c[name]], lp.col_upper[c[name]] = lo, hi
                start: object | tuple[np.ndarray, np.ndarray] | None = None
            else:
                lp = self.lp_arrays(x)
                if self.row_margin_k > 0.0:
                    col_pt = structural_point(self.layout, at, x, sd.delta_free_k)
                    act = self.layout.droppable_activity(lp, col_pt)   # slacks 0: a row's distance from its bounds
                    keep = self._near_rows(lp, act)
                elif drop_free:                                 # every row with a finite bound
                    keep = np.isfinite(lp.row_lower) | np.isfinite(lp.row_upper)
                else:                                           # every row (rows by need off)
                    keep = np.ones(self.layout.n_rows, dtype=bool)
                start, start_from = None, None
                if kind in bases:
                    assert loaded is not None                   # a kind solved in this solve is loaded
                    start, start_from = hs.getBasis(), (hs, loaded[1], loaded[2], loaded[3], loaded[4])
                elif kind in carried and kind in o.carry_bases:
                    start = carried.pop(kind)
                    from_carried = True
                    if self.repairs_basis:
                        start = self.layout.repair_basis(lp, *start)
                elif last_basis is not None:
                    start, start_from = last_basis[0].getBasis(), last_basis
                elif o.warm_basis:
                    col, act_pt = primal_point(self.layout, at, x, lp, sd.delta_free_k)
                    start = (_status(col, lp.col_lower, lp.col_upper), _status(act_pt, lp.row_lower, lp.row_upper))
                if start_from is not None:
                    from_hs, from_lp, from_keep, from_cols, from_res = start_from
                    grown = keep | from_keep
                    if not np.array_equal(grown, from_keep):      # the start basis's LP had other rows
                        start = self._full_status(from_hs, from_lp, from_keep, from_cols, from_res.col,
                                                  from_res.row_value)
                    keep = grown
            choose = from_carried and kind == "tr" and self.choose_carried_tr
            if choose:
                hs.setOptionValue("simplex_strategy", 0)     # HiGHS's choice: primal from a primal-feasible start
            try:
                res, keep, cols = self._solve_lp(hs, lp, keep, x, start, bounds_only=bounds_only,
                                                 keep_duals=kind == "polish" and o.certificate,
                                                 repaired=from_carried and self.repairs_basis)
            finally:
                if choose:
                    hs.setOptionValue("simplex_strategy", 1)  # the dual simplex for every other LP of the kind
            self._loaded[kind] = (at.serial, lp, keep, cols, res)
            if self.trace is not None:
                self.trace.append((n_lp, kind + ("-bounds" if bounds_only else ""), res.simplex_iterations,
                                   time.process_time() - c0, res.status))
            n_lp += 1
            n_simplex += res.simplex_iterations
            highs_s += res.seconds
            if res.ok:
                bases[kind] = True
                last_basis = (hs, lp, keep, cols, res)
                if kind in o.carry_bases:
                    last_lp[kind] = (res, lp)
            return res

        def polish(at: Iterate, bound: float) -> tuple[Iterate, LpSolution | None]:
            """Exact LP for the flows of ``at``; the re-simulated result if it is not worse than ``bound``."""
            x = self.numbers(pb, sd, at, None)
            res = run(x, "polish", at)
            if not res.ok:
                return at, None
            sol = self._read(res)
            cand = self._iterate(pb, sd, at.v, sol["u"], sol["s"], interval=at.interval)
            if cand.merit <= bound + 1e-9 * max(1.0, abs(bound)):
                return cand, res
            return at, None

        skip_polish = ((o.skip_feasible_polish and warm is not None and it.ev.max_violation <= 1e-9)
                       or (bool(carried) and self.skips_carried_start_polish(pb)))
        if o.polish_first and not skip_polish:
            stop = guard()
            if stop is None:
                it, last_polish = polish(it, it.merit)
                history.append(it.merit)
        for k_it in range(1, o.max_iter + 1):
            if last_polish is not None:
                cert = self._certificate(pb, sd, it, last_polish, radius)
                if self.trace is not None:
                    self.trace.append(("cert", cert, tol(), radius))
                if cert is not None and cert <= tol():
                    status = "ok"
                    n_skipped += 1
                    n_certified += 1
                    k_it -= 1
                    break
            stop = guard()
            if stop is not None:
                status = stop
                k_it -= 1
                break
            x = self.numbers(pb, sd, it, radius)
            res = run(x, "tr", it)
            if not res.ok:
                radius *= 0.25
                if radius < o.radius_min:
                    status = f"solver-error: {res.status}"
                    break
                continue
            sol = self._read(res)
            predicted = it.merit - res.objective
            if self.trace is not None:
                self.trace.append(("pred", predicted, tol(), radius))
            if predicted <= tol():
                status = "ok"
                # the final polish could gain at most ``predicted`` if no trust-region bound on u or m
                # binds here (then this LP's value is <= the polish LP's, docs/mpc.md §3): known
                polish_known = not _trust_bounds_binding(pb, x, sol, res.col_dual, self.layout)
                if self.trace is not None:
                    self.trace.append(("tr-active", int(not polish_known), 0.0, radius))
                break
            cand = self._iterate(pb, sd, sol["v"], sol["u"], sol["s"])
            cand_polish: LpSolution | None = None
            actual = it.merit - cand.merit
            ratio = actual / predicted
            if o.soc and ratio < o.soc_below_ratio and guard() is None:
                # second-order correction: with the candidate's flows fixed the model is exact, so
                # re-solve (u, m, S, w) for them and judge that point instead (docs/mpc.md §3 step 4)
                cand2, pol = polish(cand, np.inf)
                ratio_before = ratio
                if pol is not None and cand2.merit < cand.merit:
                    cand, cand_polish = cand2, pol
                    actual = it.merit - cand.merit
                    ratio = actual / predicted
                if self.trace is not None:         # what the correction changed (lp_census.py --soc)
                    self.trace.append(("soc", ratio_before, ratio, radius))
            if self.trace is not None:
                self.trace.append(("ratio", ratio, float(np.max(np.abs(sol["v"] - it.v))), radius))
            if ratio >= o.accept_ratio:
                step = float(np.max(np.abs(sol["v"] - it.v)))
                it = cand
                last_polish = cand_polish
                history.append(it.merit)
                if ratio >= o.good_ratio and step >= 0.9 * radius:
                    radius = min(2.0 * radius, o.radius_max)
                elif ratio < 0.25:
                    radius *= 0.5
            else:
                if o.stop_on_reject and predicted <= o.reject_stop_factor * tol():
                    status = "ok"
                    break
                radius *= 0.25
            if radius < o.radius_min:
                status = "ok"
                break
        if o.polish and not status.startswith("solver-error") and status not in (GUARD_STATUS, "lp-limit"):
            known = polish_known or (last_polish is not None and
                                     np.array_equal(mixing_sign(it, sd), last_polish.numbers.sig))
            if known:
                n_skipped += 1
            elif guard() is None:
                it, _ = polish(it, it.merit)
                history.append(it.merit)
        plan = Plan(it.v, it.u, it.s, recirc=it.ev.recirc, fan_effect_pmv=it.ev.fan_effect_pmv)
        if o.carry_true_basis:
            # the HiGHS basis of the last LP of each carried kind (still loaded in its instance)
            points = {}
            for kind, (res, lp) in last_lp.items():
                loaded = self._loaded[kind]
                if loaded[4] is res:       # the instance of that kind still holds this LP
                    points[kind] = self._full_status(self.highs_by_kind[kind], lp, loaded[2], loaded[3], res.col,
                                                     res.row_value)
        else:
            points = {kind: (_status(res.col, lp.col_lower, lp.col_upper), _status(res.row_value, lp.row_lower, lp.row_upper))
                      for kind, (res, lp) in last_lp.items()}
        return ScpResult(plan=plan, evaluation=it.ev, status=status, iterations=max(k_it, 0), lp_solves=n_lp,
                         simplex_iterations=n_simplex, wall_s=time.perf_counter() - t_start,
                         cpu_s=time.process_time() - c_start, highs_s=highs_s, lps_skipped=n_skipped, lps_certified=n_certified, history=history,
                         highs_run_cpu_s=self._run_cpu,
                         lp_points=points, static=sd)

    def _read(self, res: LpSolution) -> dict[str, np.ndarray]:
        c = self.layout.cols
        col = res.col
        out = {"v": col[c["V"]], "u": col[c["u"]], "m": col[c["m"]]}
        out["s"] = col[c["S"]] if "S" in c else np.zeros((self.layout.n, self.layout.h))
        if self.layout.move_blocking and self._blocks_of is not None:
            # the LP holds a block to its feasibility tolerance; the plan holds it exactly
            v_free, s_free = self._blocks
            out["v"], out["s"] = block_mean(out["v"], v_free), block_mean(out["s"], s_free)
        return out


# ---------------------------------------------------------------------- helpers (pure)
def row_margin_for(opt: ScpOptions, n_rooms: int) -> float:
    """The rows-by-need margin [K] of a problem with ``n_rooms`` rooms (0: HiGHS gets every row): the
    explicit ``lp_row_margin_k`` at every size, or by size when it is None (docs/mpc.md §3, §5.10)."""
    if opt.lp_row_margin_k is not None:
        return max(0.0, float(opt.lp_row_margin_k))
    return float(opt.row_margin_large_k) if n_rooms >= opt.row_margin_min_rooms else 0.0


def move_blocks(sd: StaticData, fine_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Move blocks (docs/mpc.md §3): (channels, H-1) for the flows and (rooms, H-1) for the heater duty,
    True where step k = 1..H-1 may differ from step k-1. The first ``fine_steps`` steps are free; after
    them a value is held within each clock hour (the supply-temperature blocks, ``sd.new_block``) and a
    block also ends where the variable's bounds change (a zone's occupied minimum flow, the heater's
    occupied-only bound), so no bound is tightened by the blocking."""
    h = sd.new_block.size
    early = np.arange(1, h) < fine_steps
    base = early | sd.new_block[1:]
    v_free = base[None, :] | (sd.flow_lo[:, 1:] != sd.flow_lo[:, :-1]) | (sd.flow_hi[:, 1:] != sd.flow_hi[:, :-1])
    s_ub = np.asarray(sd.heater_ub, float)
    s_free = base[None, :] | (s_ub[:, 1:] != s_ub[:, :-1])
    return v_free, s_free


def block_mean(a: np.ndarray, free: np.ndarray) -> np.ndarray:
    """``a`` (rows, H) with every block (``free``: (rows, H-1), True where step k starts a new block)
    replaced by its mean: the nearest block-constant plan in least squares, inside the bounds when the
    bounds are constant within the blocks."""
    a = np.asarray(a, float)
    if a.size == 0:
        return a
    rows, h = a.shape
    block = np.concatenate([np.zeros((rows, 1), dtype=np.int64), np.cumsum(free, axis=1)], axis=1)
    key = (block + (np.arange(rows) * h)[:, None]).ravel()
    sums = np.bincount(key, weights=a.ravel(), minlength=rows * h)
    counts = np.bincount(key, minlength=rows * h)
    return (sums[key] / counts[key]).reshape(rows, h)


def comfort_rows(lay: LpLayout, sd: StaticData, limit_lo: np.ndarray, limit_hi: np.ndarray, *,
                 penalty_comfort: float, penalty_limits: float) -> dict[str, object]:
    """Right-hand sides (Delta^0 moved in), slack bounds and slack costs of the comfort rows of ``lay``.

    ``limit_lo``/``limit_hi`` (n, H): rhs of the room limits at grid points 1..H.

    Merged rows (no fan): grid point p bounds interval p-1 (at its end) and interval p (at its
    start); its bound is theirs (equal when both are occupied) and its slack costs M_c times the
    number of occupied intervals among them, so that the penalty equals that of the per-interval
    rows. With merged limits (``lay.merged_limits``) the row also carries the room limit l of that
    grid point: T + s_c + s_l >= max(c, l) with s_c <= c - l, cost(s_c) = w M_c and
    cost(s_l) = w M_c + M_l, whose penalty is w M_c (c - T)+ + M_l (l - T)+ exactly (c >= l: the
    comfort band inside the room limits); the upper side mirrors it."""
    lo0, lo1 = sd.comfort_lo
    hi = sd.comfort_hi
    d0 = sd.delta_free_k
    n, h = lo0.shape
    if not lay.merged_comfort:
        lo = np.stack([lo0 - d0[:, :h], lo1 - d0[:, 1:]], axis=-1)
        up = np.stack([hi - d0[:, :h], hi - d0[:, 1:]], axis=-1)
        inf = np.full(lo.shape, np.inf)
        cost = np.full(lo.shape, penalty_comfort)
        return dict(comfort_lo=lo, comfort_hi=up, comfort_slack_ub=(inf, inf), comfort_slack_cost=(cost, cost))
    c_lo = np.full((n, h + 1), -np.inf)
    c_hi = np.full((n, h + 1), np.inf)
    c_lo[:, :h] = np.maximum(c_lo[:, :h], lo0)
    c_lo[:, 1:] = np.maximum(c_lo[:, 1:], lo1)
    c_hi[:, :h] = np.minimum(c_hi[:, :h], hi)
    c_hi[:, 1:] = np.minimum(c_hi[:, 1:], hi)
    c_lo, c_hi = c_lo - d0, c_hi - d0
    weight = np.zeros((n, h + 1))
    weight[:, :h] += np.isfinite(lo0)
    weight[:, 1:] += np.isfinite(lo1)
    w_cost = penalty_comfort * np.maximum(weight, 1.0)
    if not lay.merged_limits:
        inf = np.full((n, h + 1), np.inf)
        return dict(comfort_lo=c_lo, comfort_hi=c_hi, comfort_slack_ub=(inf, inf), comfort_slack_cost=(w_cost, w_cost))
    l_lo = np.full((n, h + 1), -np.inf)
    l_hi = np.full((n, h + 1), np.inf)
    l_lo[:, 1:], l_hi[:, 1:] = limit_lo, limit_hi            # no limit row at the fixed initial state
    out: dict[str, object] = dict(comfort_lo=np.maximum(c_lo, l_lo), comfort_hi=np.minimum(c_hi, l_hi))
    with np.errstate(invalid="ignore"):
        cap_lo = np.where(np.isfinite(c_lo), np.where(np.isfinite(l_lo), np.maximum(c_lo - l_lo, 0.0), np.inf), 0.0)
        cap_hi = np.where(np.isfinite(c_hi), np.where(np.isfinite(l_hi), np.maximum(l_hi - c_hi, 0.0), np.inf), 0.0)
    lim_ub = np.where(np.isfinite(l_lo), np.inf, 0.0)
    comfort_first_lo = np.isfinite(c_lo) & (c_lo >= l_lo)
    comfort_first_hi = np.isfinite(c_hi) & (c_hi <= l_hi)
    out["comfort_slack_ub"] = (cap_lo, cap_hi)
    out["comfort_slack_cost"] = (w_cost, w_cost)
    out["limit_slack_ub"] = (lim_ub, lim_ub)
    out["limit_slack_cost"] = (penalty_limits + np.where(comfort_first_lo, w_cost, 0.0),
                               penalty_limits + np.where(comfort_first_hi, w_cost, 0.0))
    return out


def structural_point(lay: LpLayout, it: Iterate, x: LpNumbers, delta_free_k: np.ndarray) -> np.ndarray:
    """Every column's value at iterate ``it`` in the LP ``x`` except the slacks (0): states, heater
    part of Delta, controls clipped into their LP bounds, coil and fan power."""
    c = lay.cols
    col = np.zeros(lay.n_cols)
    col[c["T"]] = it.t
    if lay.heater:
        col[c["H"]] = it.d - delta_free_k          # the heater part of Delta
        col[c["S"]] = it.s
    col[c["V"]] = np.clip(it.v, x.v_lo, x.v_hi)
    col[c["u"]] = np.clip(it.u, x.u_lo, x.u_hi)
    col[c["m"]] = np.clip(it.mx, x.m_lo, x.m_hi)
    vbar = x.v_bar_total
    col[c["qh"]] = np.maximum(0.0, x.g_heat * vbar * (it.u - it.mx))
    col[c["qc"]] = np.maximum(0.0, x.g_cool * vbar * (it.mx - it.u))
    if lay.fan_tangent_rows:
        col[c["pf"]] = x.k_fan * vbar ** 2
    if lay.fan:
        col[c["w"]] = np.clip(it.ev.fan_effect_pmv, 0.0, x.fan_ub)
    return col


def primal_point(lay: LpLayout, it: Iterate, x: LpNumbers, lp: HighsLpArrays,
                 delta_free_k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every column's value at iterate ``it`` in the LP ``x`` (states, coil and fan power, slacks at
    the violations) and every row's activity: the LP point of the iterate."""
    c, r = lay.cols, lay.rows
    col = structural_point(lay, it, x, delta_free_k)
    act = lay.activity(lp, col)                   # slacks still 0: the rows' violations give them
    with np.errstate(invalid="ignore"):
        short_lo = np.nan_to_num(np.maximum(0.0, lp.row_lower[r["cLo"]] - act[r["cLo"]]), posinf=0.0)
        short_hi = np.nan_to_num(np.maximum(0.0, act[r["cHi"]] - lp.row_upper[r["cHi"]]), posinf=0.0)
        if lay.merged_limits:                         # the comfort slack first (up to its cap), then the limit's
            col[c["scl"]] = np.minimum(short_lo, lp.col_upper[c["scl"]])
            col[c["sll"]] = short_lo - col[c["scl"]]
            col[c["sch"]] = np.minimum(short_hi, lp.col_upper[c["sch"]])
            col[c["slh"]] = short_hi - col[c["sch"]]
        else:
            col[c["scl"]], col[c["sch"]] = short_lo, short_hi
            col[c["sl"]] = np.maximum.reduce([lp.row_lower[r["lLo"]] - act[r["lLo"]],
                                              act[r["lHi"]] - lp.row_upper[r["lHi"]], np.zeros(r["lLo"].shape)])
    return col, lay.activity(lp, col)


def _trust_bounds_binding(pb: MpcProblem, x: LpNumbers, sol: dict[str, np.ndarray], col_dual: np.ndarray,
                          lay: LpLayout, tol: float = 1e-9) -> bool:
    """True if a trust-region bound on u or m (not a physical bound) binds at an LP optimum: the
    column is at that bound with a nonzero reduced cost. Without one, the optimal primal-dual pair
    stays optimal when the trust region on u and m is removed (LP duality)."""
    u_phys_lo = np.full(pb.horizon, pb.supply_temp_min_c)
    u_phys_hi = np.full(pb.horizon, pb.supply_temp_max_c)
    if pb.u_hold_c is not None:
        u_phys_lo[0] = u_phys_hi[0] = pb.u_hold_c
    u, m = sol["u"], sol["m"]
    du = np.abs(col_dual[lay.cols["u"]]) > tol
    dm = np.abs(col_dual[lay.cols["m"]]) > tol
    return bool(np.any(du & (x.u_lo > u_phys_lo + tol) & (u <= x.u_lo + tol))
                or np.any(du & (x.u_hi < u_phys_hi - tol) & (u >= x.u_hi - tol))
                or np.any(dm & (x.m_lo > -60.0 + tol) & (m <= x.m_lo + tol))
                or np.any(dm & (x.m_hi < 60.0 - tol) & (m >= x.m_hi - tol)))


def _nonbasic_status(value: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """HiGHS status codes of nonbasic variables at ``value``: 2 at (nearer to) a finite upper bound,
    0 at the lower one, 3 (zero) for a free variable."""
    with np.errstate(invalid="ignore"):
        upper_nearer = np.isfinite(upper) & (~np.isfinite(lower) | (np.abs(value - upper) < np.abs(value - lower)))
    out = np.where(upper_nearer, 2, 0)
    out[~np.isfinite(lower) & ~np.isfinite(upper)] = 3
    return out.astype(np.int64)


def _status(value: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    """HiGHS basis status codes: 0 at lower, 2 at upper, 1 basic (free or strictly between)."""
    at_lo = np.isfinite(lower) & (np.abs(value - lower) <= tol * np.maximum(1.0, np.abs(lower)))
    at_hi = np.isfinite(upper) & (np.abs(value - upper) <= tol * np.maximum(1.0, np.abs(upper)))
    out = np.ones(value.shape, dtype=np.int64)
    out[at_hi] = 2
    out[at_lo] = 0
    return out


def mixing_sign(it: Iterate, sd: StaticData) -> np.ndarray:
    """(H,) sign of T_ret - T_ex at the iterate: which side of the outdoor air the mixed-air segment
    lies (docs/mpc.md §2, recirculation), +1 where T_ret >= T_ex."""
    t_ret = 0.5 * (it.t[:, :-1] + it.t[:, 1:]).mean(axis=0)
    return np.where(t_ret - sd.t_out_c >= 0.0, 1.0, -1.0)


@dataclass
class HourBlocks:
    """The supply-temperature blocks of one decision (``free_u_where_no_flow``): decision data, formed once per
    decision (``hour_blocks``) instead of at every iterate; a block's steps and outdoor mean are formed the first
    time the block has no flow (in winter most blocks always have flow)."""

    block: np.ndarray                  # (H,) block number of every step
    n_blocks: int
    held: bool                         # block 0 is held at the previous decision's u
    t_low_mean_c: float                # mean lower comfort bound of the rooms
    t_out_c: np.ndarray                # (H,) outdoor temperature of the decision
    _steps: dict[int, tuple[np.ndarray, np.ndarray, float]] = field(default_factory=dict)

    def steps(self, b: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Block ``b``'s steps, the grid points after them, and its mean outdoor temperature [degC]."""
        got = self._steps.get(b)
        if got is None:
            ks = np.flatnonzero(self.block == b)
            got = self._steps[b] = (ks, ks + 1, float(self.t_out_c[ks].mean()))
        return got


def hour_blocks(pb: MpcProblem, sd: StaticData) -> HourBlocks:
    """The u blocks of ``pb`` (new_block with step 0 starting the first block)."""
    nb = sd.new_block.copy()
    held = not nb[0]
    nb[0] = True
    block = np.cumsum(nb) - 1
    return HourBlocks(block=block, n_blocks=int(block[-1]) + 1, held=held, t_low_mean_c=float(np.mean(pb.t_low_c)),
                      t_out_c=sd.t_out_c)


def free_u_where_no_flow(pb: MpcProblem, sd: StaticData, v: np.ndarray, u: np.ndarray, s: np.ndarray,
                         mp: IntervalMap, t_c: np.ndarray | None = None, blocks: HourBlocks | None = None) -> np.ndarray:
    """Re-seat u of every hour block without any flow where a flow would be useful (docs/mpc.md §3 step 2).

    Where V = 0 the value of u changes nothing, but it sets the LP's linearisation: the flow's
    effect on the rooms is rho sigma (u - T) and on the coil power rho sigma |u - m| / eta, both
    linear in u with the slope at the iterate. An arbitrary u makes every flow look useless (V = 0
    is a saddle of the bilinear model), so the block's u is moved to the value that makes a flow
    most useful for what the rooms need at the iterate; the plan's objective is unchanged:

    * rooms below the lower edge of their comfort band (heating): u = u_max;
    * otherwise (cooling): u = T_ex if the outdoor air is cooler than the rooms (free cooling), else u_min.

    ``t_c``: the room temperatures (n, H+1) of the plan if already simulated (u changes nothing
    where there is no flow, so they are those of the returned plan too); ``blocks``: ``hour_blocks(pb, sd)``
    if already formed (the same numbers). Returns ``u`` itself (the same object) when nothing is re-seated.
    """
    hb = blocks if blocks is not None else hour_blocks(pb, sd)
    vt = np.asarray(v, float).sum(axis=0)
    flow_in_block = np.bincount(hb.block, weights=vt > 1e-9, minlength=hb.n_blocks) > 0
    empty = [b for b in np.flatnonzero(~flow_in_block).tolist() if not (b == 0 and hb.held)]
    if not empty:
        return u
    u = u.copy()
    if t_c is None:
        t_c, _ = simulate(np.asarray(pb.t0_c, float), np.asarray(pb.delta0_k, float), None, u, s, sd.t_out_c, sd.occ,  # type: ignore[arg-type]  # flows come with `interval`
                          sd.params, n_sub=pb.n_sub, tau_s=pb.tau_s, single_region=pb.single_region, interval=mp)
    t = t_c
    for b in empty:
        ks, points, t_ex = hb.steps(b)
        t_room = float(t[:, points].mean())
        if t_room < hb.t_low_mean_c:
            val = pb.supply_temp_max_c
        elif t_ex < t_room:
            val = t_ex
        else:
            val = pb.supply_temp_min_c
        u[ks] = float(np.clip(val, pb.supply_temp_min_c, pb.supply_temp_max_c))
    return u
