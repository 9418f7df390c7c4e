"""The PREVIOUS SCP solver (selectable with the option scp_solver = "legacy"): Pyomo persistent model +
in-place HiGHS coefficient updates. Kept as the baseline of benchmarks/bench_mpc.py; the default
solver is ``scp.py`` (docs/mpc.md §3). Its wall-clock budget is, like the new solver's, only a
safety net whose firing the controller records (status "wallclock-guard").

The problem (``problem.py``) is bilinear only through the flows: for FIXED flows the composed
dynamics are affine in (T, Delta, u, S), and the power is linear once the recirculation choice
is written with the mixed-air temperature m = T_mx as a variable (exact reformulation below).
The scheme therefore linearises in the flow V only:

* dynamics  T_{k+1} = phi(V) T_k + psi(V) Delta_k + g_u(V) u_k + g_s(V) S_k + c(V)
  -> first-order Taylor expansion in V around the iterate (coefficients and derivatives from
  ``dynamics.interval_map``);
* coil power  q_h >= rho sigma V (u - m)/eta_h,  q_c >= rho sigma V (m - u)/eta_c,  q >= 0
  (exact for T_cu = min(u, T_mx): the optimum takes the larger of 0 and the product) with the
  product V (u - m) linearised around the iterate;
* mixed air  m in segment[T_ex + r_min (T_ret - T_ex), T_ex + r_max (T_ret - T_ex)]: with the
  sign sigma of (T_ret - T_ex) taken from the iterate this is two linear inequalities (exact on
  that side; a restriction, never a relaxation, if the sign would flip);
* fan power k_f V^2 (convex) as the maximum of tangents at fixed flows plus one tangent at the
  iterate - exact at the iterate; an LP instead of a QP because HiGHS's QP solver took ~0.2 s per
  subproblem here against ~5 ms for a warm-started dual simplex LP;
* comfort and room limits get L1-penalised slacks, so every subproblem is feasible.

Each subproblem is an LP with a box trust region on V, u and m. A step is accepted only if
it lowers the merit function evaluated on the TRUE model (``problem.evaluate``: composed 30-s
dynamics, exact power with the best r, exact penalties); the radius shrinks on rejection or poor
agreement and grows on very good agreement. After convergence a final "polish" LP fixes V at the
accepted iterate and re-optimises everything else without a trust region; with V fixed the model
is exact, so its states equal the simulation of its controls and its constraint violations are
those of the nonlinear model (to round-off).

Two globalisation devices (docs/mpc.md §3): a second-order correction (a step that fails the
ratio test is re-judged after re-solving the exact fixed-flow LP at its flows, which removes the
small true comfort violations of the LP's linearised states), and re-seating u of hour blocks
without flow (u is arbitrary there, and a bad value makes V = 0 a saddle of the bilinear model).

The Pyomo model is built ONCE per (structure, horizon) with mutable Params for every coefficient
that changes (linearisation, forecasts, initial state, bands, trust region) and attached to the
persistent HiGHS interface ``pyomo.contrib.solver.solvers.highs.Highs``. Two update paths:

``update="pyomo"``   set the Params and let the persistent interface push them
                     (``update_parameters``; one Python call per coefficient inside Pyomo);
``update="direct"``  (default) write the same numbers straight into the persistent HiGHS
                     instance with pre-computed row/column indices (bulk bound updates, one
                     ``changeCoeff`` per matrix entry) - identical model, about 10x less overhead.
Both are tested to give the same solution.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import highspy
import numpy as np
import pyomo.environ as pyo
from pyomo.contrib.solver.solvers.highs import Highs

from thermalsim.control.mpc.dynamics import interval_map, simulate
from thermalsim.control.mpc.problem import Evaluation, MpcProblem, Plan, best_mixing, evaluate, room_flows
from thermalsim.physics.comfort import P1

#: Fixed tangent points of the fan-power outer approximation [m^3/s]; one more moves with the iterate.
FAN_TANGENTS_M3_S: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 3.0)
BIG = 1.0e4   # inactive-row bound [K]; HiGHS treats |x| >= 1e20 as infinite, 1e4 keeps the row harmless


@dataclass(frozen=True)
class ScpOptions:
    """Tuning of the SCP scheme (documented in docs/mpc.md)."""

    max_iter: int = 40
    radius_init: float = 0.25          # trust radius on V [m^3/s]; u and m get radius * u_scale
    radius_min: float = 1e-4
    radius_max: float = 4.0
    u_scale_k_per_m3_s: float = 20.0   # K of u / m per m^3/s of trust radius
    u_radius_floor_k: float = 0.0      # smallest trust radius on u and m [K]
    accept_ratio: float = 0.1
    good_ratio: float = 0.75
    tol_rel: float = 1e-5              # stop when the predicted decrease < tol_rel * |merit| + tol_abs
    tol_abs: float = 1e-7
    time_budget_s: float = 20.0
    update: str = "direct"             # "direct" | "pyomo"
    polish: bool = True
    polish_every: bool = False         # exact fixed-flow LP after every accepted step
    polish_first: bool = True          # exact fixed-flow LP at the start point (optimal u, S for its flows)
    soc_below_ratio: float = 0.75      # SOC when the ratio is below this (0 = never)
    soc: bool = True                   # second-order correction: a step that fails the ratio test is
                                       # re-tried with its flows fixed and (u, m, S, w) re-optimised exactly


@dataclass
class ScpResult:
    plan: Plan
    evaluation: Evaluation
    status: str                        # "ok" | "max-iter" | "time-budget" | "solver-error: ..."
    iterations: int
    qp_solves: int
    wall_s: float
    highs_s: float
    history: list[float] = field(default_factory=list)
    lp_solves: int = 0                 # every LP, the start polish included
    simplex_iterations: int = 0


class ScpMpcSolver:
    """Builds the Pyomo model once for a problem *structure* and solves instances of it.

    Structure = (n_rooms, horizon, channels, zones); everything else is a mutable parameter,
    so one solver serves every decision of a run.
    """

    def __init__(self, structure: MpcProblem, options: ScpOptions | None = None):
        self.opt = options or ScpOptions()
        if self.opt.update not in ("direct", "pyomo"):
            raise ValueError(f"ScpOptions.update must be 'direct' or 'pyomo', got {self.opt.update!r}")
        self.n = structure.n_rooms
        self.h = structure.horizon
        self.channel_rooms = [list(c) for c in structure.channel_rooms]
        self.zone_channels = [list(z) for z in structure.zone_channels]
        self.room_channel = structure.room_channel()
        self.share = structure.room_share()
        self.debug = False
        t0 = time.perf_counter()
        self._build()
        self.build_s = time.perf_counter() - t0

    def matches(self, problem: MpcProblem) -> bool:
        return (problem.n_rooms == self.n and problem.horizon == self.h
                and [list(c) for c in problem.channel_rooms] == self.channel_rooms
                and [list(z) for z in problem.zone_channels] == self.zone_channels)

    # ------------------------------------------------------------------ model construction
    def _build(self) -> None:
        n, h = self.n, self.h
        nc = len(self.channel_rooms)
        m = pyo.ConcreteModel(name="thermalsim-mpc-scp")
        J, K, P, C = range(n), range(h), range(h + 1), range(nc)
        m.J, m.K, m.P, m.C = pyo.Set(initialize=J), pyo.Set(initialize=K), pyo.Set(initialize=P), pyo.Set(initialize=C)
        mut = dict(mutable=True, initialize=0.0)
        # --- parameters (all mutable) ---
        for name in ("phi", "psi", "gu", "gs", "gv", "c0", "bn", "ls", "lc", "slb", "sub", "wub"):
            setattr(m, name, pyo.Param(m.J, m.K, **mut))
        m.E = pyo.Set(initialize=(0, 1))            # grid point p = k + e of interval k
        m.clo = pyo.Param(m.J, m.K, m.E, **mut)
        m.chi = pyo.Param(m.J, m.K, m.E, **mut)
        m.T0 = pyo.Param(m.J, **mut)
        m.D0 = pyo.Param(m.J, **mut)
        for name in ("vlb", "vub"):
            setattr(m, name, pyo.Param(m.C, m.K, **mut))
        for name in ("ulb", "uub", "mlb", "mub", "hlo", "hhi", "sig", "tex", "vbar", "dum", "rmin", "rmax",
                     "gh", "gc", "kf", "dt"):
            setattr(m, name, pyo.Param(m.K, **mut))
        m.qhe = pyo.Param(m.J, **mut)
        m.tmin = pyo.Param(**mut)
        m.tmax = pyo.Param(**mut)
        m.Mc = pyo.Param(**mut)
        m.Ml = pyo.Param(**mut)
        m.NT = pyo.Set(initialize=range(len(FAN_TANGENTS_M3_S) + 1))
        m.vtan = pyo.Param(m.K, m.NT, **mut)
        m.zlo = pyo.Param(range(len(self.zone_channels)), m.K, **mut)
        m.zhi = pyo.Param(range(len(self.zone_channels)), m.K, **mut)
        # --- variables ---
        m.T = pyo.Var(m.J, m.P)
        m.D = pyo.Var(m.J, m.P)
        m.DS = pyo.Var(m.J, m.P)        # heater part of D (robust lower comfort bound; 0 when nominal)
        m.lsr = pyo.Param(m.J, m.K, **mut)
        m.V = pyo.Var(m.C, m.K, bounds=lambda mm, c, k: (mm.vlb[c, k], mm.vub[c, k]))
        m.u = pyo.Var(m.K, bounds=lambda mm, k: (mm.ulb[k], mm.uub[k]))
        m.mx = pyo.Var(m.K, bounds=lambda mm, k: (mm.mlb[k], mm.mub[k]))
        m.qh = pyo.Var(m.K, bounds=(0.0, None))
        m.qc = pyo.Var(m.K, bounds=(0.0, None))
        m.pf = pyo.Var(m.K, bounds=(0.0, None))
        m.S = pyo.Var(m.J, m.K, bounds=lambda mm, j, k: (mm.slb[j, k], mm.sub[j, k]))
        m.w = pyo.Var(m.J, m.K, bounds=lambda mm, j, k: (0.0, mm.wub[j, k]))
        m.scl = pyo.Var(m.J, m.K, m.E, bounds=(0.0, None))
        m.sch = pyo.Var(m.J, m.K, m.E, bounds=(0.0, None))
        m.sl = pyo.Var(m.J, range(1, h + 1), bounds=(0.0, None))
        rc = self.room_channel
        # --- constraints ---
        m.dynT = pyo.Constraint(m.J, m.K, rule=lambda mm, j, k: (
            mm.T[j, k + 1] - mm.phi[j, k] * mm.T[j, k] - mm.psi[j, k] * mm.D[j, k] - mm.gu[j, k] * mm.u[k]
            - mm.gs[j, k] * mm.S[j, k] - mm.gv[j, k] * mm.V[int(rc[j]), k] == mm.c0[j, k]))
        m.dynD = pyo.Constraint(m.J, m.K, rule=lambda mm, j, k: (
            mm.D[j, k + 1] - mm.bn[j, k] * mm.D[j, k] - mm.ls[j, k] * mm.S[j, k] == mm.lc[j, k]))
        m.initT = pyo.Constraint(m.J, rule=lambda mm, j: mm.T[j, 0] == mm.T0[j])
        m.initD = pyo.Constraint(m.J, rule=lambda mm, j: mm.D[j, 0] == mm.D0[j])
        m.dynDS = pyo.Constraint(m.J, m.K, rule=lambda mm, j, k: (
            mm.DS[j, k + 1] - mm.bn[j, k] * mm.DS[j, k] - mm.lsr[j, k] * mm.S[j, k] == 0.0))
        m.initDS = pyo.Constraint(m.J, rule=lambda mm, j: mm.DS[j, 0] == 0.0)
        m.hold = pyo.Constraint(range(1, h), rule=lambda mm, k: pyo.inequality(mm.hlo[k], mm.u[k] - mm.u[k - 1], mm.hhi[k]))
        vtot = {k: sum(m.V[c, k] for c in C) for k in K}
        tret = {k: sum(m.T[j, k] + m.T[j, k + 1] for j in J) * (0.5 / n) for k in K}
        m.mixA = pyo.Constraint(m.K, rule=lambda mm, k: mm.sig[k] * (
            mm.mx[k] - mm.rmin[k] * tret[k] - (1.0 - mm.rmin[k]) * mm.tex[k]) >= 0.0)
        m.mixB = pyo.Constraint(m.K, rule=lambda mm, k: mm.sig[k] * (
            mm.rmax[k] * tret[k] + (1.0 - mm.rmax[k]) * mm.tex[k] - mm.mx[k]) >= 0.0)
        m.heat = pyo.Constraint(m.K, rule=lambda mm, k: mm.qh[k] - mm.gh[k] * (
            mm.vbar[k] * mm.u[k] - mm.vbar[k] * mm.mx[k] + mm.dum[k] * vtot[k]) >= -mm.gh[k] * mm.vbar[k] * mm.dum[k])
        m.cool = pyo.Constraint(m.K, rule=lambda mm, k: mm.qc[k] - mm.gc[k] * (
            mm.vbar[k] * mm.mx[k] - mm.vbar[k] * mm.u[k] - mm.dum[k] * vtot[k]) >= mm.gc[k] * mm.vbar[k] * mm.dum[k])
        # fan power k_f V^2 as the max of tangents (fixed points + one at the iterate): exact at the iterate
        m.fan = pyo.Constraint(m.K, m.NT, rule=lambda mm, k, i: (
            mm.pf[k] - 2.0 * mm.kf[k] * mm.vtan[k, i] * vtot[k] >= -mm.kf[k] * mm.vtan[k, i] * mm.vtan[k, i]))
        m.comfLo = pyo.Constraint(m.J, m.K, m.E, rule=lambda mm, j, k, e: (
            mm.T[j, k + e] + mm.D[j, k + e] - mm.DS[j, k + e] - mm.w[j, k] / P1 + mm.scl[j, k, e] >= mm.clo[j, k, e]))
        m.comfHi = pyo.Constraint(m.J, m.K, m.E, rule=lambda mm, j, k, e: (
            mm.T[j, k + e] + mm.D[j, k + e] - mm.w[j, k] / P1 - mm.sch[j, k, e] <= mm.chi[j, k, e]))
        m.limTlo = pyo.Constraint(m.J, range(1, h + 1), rule=lambda mm, j, p: mm.T[j, p] + mm.sl[j, p] >= mm.tmin)
        m.limThi = pyo.Constraint(m.J, range(1, h + 1), rule=lambda mm, j, p: mm.T[j, p] - mm.sl[j, p] <= mm.tmax)
        m.limOlo = pyo.Constraint(m.J, range(1, h + 1), rule=lambda mm, j, p: mm.T[j, p] + mm.D[j, p] + mm.sl[j, p] >= mm.tmin)
        m.limOhi = pyo.Constraint(m.J, range(1, h + 1), rule=lambda mm, j, p: mm.T[j, p] + mm.D[j, p] - mm.sl[j, p] <= mm.tmax)
        multi = [z for z, ch in enumerate(self.zone_channels) if len(ch) > 1]
        m.zone = pyo.Constraint(multi, m.K, rule=lambda mm, z, k: pyo.inequality(
            mm.zlo[z, k], sum(mm.V[c, k] for c in self.zone_channels[z]), mm.zhi[z, k]))
        # expanded products: the persistent HiGHS interface rejects param * (sum with a quadratic)
        m.obj = pyo.Objective(expr=sum(
            m.dt[k] * m.qh[k] + m.dt[k] * m.qc[k] + m.dt[k] * m.pf[k]
            + sum((m.dt[k] * m.qhe[j]) * m.S[j, k] for j in J) for k in K) + m.Mc * sum(m.scl[j, k, e] + m.sch[j, k, e] for j in J for k in K for e in (0, 1))
            + m.Ml * sum(m.sl[j, p] for j in J for p in range(1, h + 1)), sense=pyo.minimize)
        self.model = m
        self.solver = Highs()
        self.solver.config.load_solutions = False
        self.solver.config.solver_options = {"output_flag": False}
        # a first set of finite parameter values so that the instance can be attached
        self._set_pyomo_defaults()
        self.solver.set_instance(m)
        self.highs = self.solver._solver_model          # the persistent highspy.Highs instance
        self.highs.setOptionValue("output_flag", False)
        # Devex pricing: after the coefficient updates of an SCP step the dual steepest-edge
        # weights would be recomputed from scratch (~50 ms here); Devex re-solves in ~5 ms.
        self.highs.setOptionValue("simplex_dual_edge_weight_strategy", 1)
        self._index_maps()

    def _set_pyomo_defaults(self) -> None:
        m = self.model
        for k in m.K:
            m.ulb[k], m.uub[k], m.mlb[k], m.mub[k] = 12.0, 35.0, -50.0, 50.0
            m.hlo[k], m.hhi[k], m.sig[k], m.rmax[k] = -BIG, BIG, 1.0, 0.8
            m.gh[k] = m.gc[k] = 1.0
        for c in m.C:
            for k in m.K:
                m.vub[c, k] = 1.0
        for z in range(len(self.zone_channels)):
            for k in m.K:
                m.zhi[z, k] = BIG
                m.zlo[z, k] = -BIG
        for j in m.J:
            for k in m.K:
                m.phi[j, k] = 0.5
                for e in (0, 1):
                    m.chi[j, k, e], m.clo[j, k, e] = BIG, -BIG

    def _index_maps(self) -> None:
        """Column/row indices of the persistent HiGHS model for the direct update path."""
        vmap = self.solver._pyomo_var_to_solver_var_map
        cmap = self.solver._pyomo_con_to_solver_con_map
        m = self.model
        n, h = self.n, self.h
        col = lambda var, idx: np.array([vmap[id(var[i])] for i in idx], dtype=np.int32)  # noqa: E731
        row = lambda con, idx: np.array([cmap[con[i]] for i in idx], dtype=np.int32)     # noqa: E731
        jk = [(j, k) for j in range(n) for k in range(h)]
        self.ix: dict[str, Any] = {
            "T_k": col(m.T, jk), "T_k1": col(m.T, [(j, k + 1) for j, k in jk]),
            "D_k": col(m.D, jk), "D_k1": col(m.D, [(j, k + 1) for j, k in jk]),
            "S": col(m.S, jk), "w": col(m.w, jk),
            "V": col(m.V, [(c, k) for c in range(len(self.channel_rooms)) for k in range(h)]),
            "V_room": col(m.V, [(int(self.room_channel[j]), k) for j, k in jk]),
            "u": col(m.u, range(h)), "u_room": col(m.u, [k for _, k in jk]),
            "mx": col(m.mx, range(h)), "qh": col(m.qh, range(h)), "qc": col(m.qc, range(h)),
            "T_all": col(m.T, [(j, p) for j in range(n) for p in range(h + 1)]),
            "D_all": col(m.D, [(j, p) for j in range(n) for p in range(h + 1)]),
            "dynT": row(m.dynT, jk), "dynD": row(m.dynD, jk), "dynDS": row(m.dynDS, jk),
            "DS_k": col(m.DS, jk),
            "initT": row(m.initT, range(n)), "initD": row(m.initD, range(n)),
            "hold": row(m.hold, range(1, h)), "mixA": row(m.mixA, range(h)), "mixB": row(m.mixB, range(h)),
            "heat": row(m.heat, range(h)), "cool": row(m.cool, range(h)),
            "comfLo0": row(m.comfLo, [(j, k, 0) for j, k in jk]), "comfLo1": row(m.comfLo, [(j, k, 1) for j, k in jk]),
            "comfHi0": row(m.comfHi, [(j, k, 0) for j, k in jk]), "comfHi1": row(m.comfHi, [(j, k, 1) for j, k in jk]),
            "limTlo": row(m.limTlo, [(j, p) for j in range(n) for p in range(1, h + 1)]),
            "limThi": row(m.limThi, [(j, p) for j in range(n) for p in range(1, h + 1)]),
            "limOlo": row(m.limOlo, [(j, p) for j in range(n) for p in range(1, h + 1)]),
            "limOhi": row(m.limOhi, [(j, p) for j in range(n) for p in range(1, h + 1)]),
            "fan": row(m.fan, [(k, i) for k in range(h) for i in range(len(FAN_TANGENTS_M3_S) + 1)]),
            "zone": row(m.zone, [(z, k) for z, ch in enumerate(self.zone_channels) if len(ch) > 1 for k in range(h)]),
        }
        self.ix["T_room"] = [self.ix["T_all"].reshape(n, h + 1)[:, k] for k in range(h)]
        self.ix["T_room1"] = [self.ix["T_all"].reshape(n, h + 1)[:, k + 1] for k in range(h)]
        self.ix["V_chan"] = self.ix["V"].reshape(len(self.channel_rooms), h)
        self.n_cols = self.highs.getNumCol()
        self.n_rows = self.highs.getNumRow()

    # ------------------------------------------------------------------ parameter updates
    def _numbers(self, pb: MpcProblem, it: dict[str, np.ndarray], radius: float | None) -> dict[str, np.ndarray]:
        """All parameter values of the subproblem linearised at iterate ``it`` (numpy)."""
        n, h = self.n, self.h
        occ = pb.occ()
        t_out = np.asarray(pb.t_out_c, dtype=float)
        vbar_c = it["V"]
        v_room = room_flows(pb, vbar_c)
        mp = interval_map(v_room, t_out[None, :], occ, pb.params(), n_sub=pb.n_sub, tau_s=pb.tau_s,
                          single_region=pb.single_region)
        tb, db, ub, sb = it["T"][:, :-1], it["D"][:, :-1], it["u"], it["S"]
        d_dv = mp.d_phi * tb + mp.d_psi * db + mp.d_g_u * ub[None, :] + mp.d_g_s * sb + mp.d_c   # dT_{k+1}/dv_room
        gv = d_dv * self.share[:, None]                                                         # per channel flow
        c0 = mp.c - gv * vbar_c[self.room_channel]
        tret = 0.5 * (it["T"][:, :-1] + it["T"][:, 1:]).mean(axis=0)
        sig = np.where(tret - t_out >= 0.0, 1.0, -1.0)
        vtot = vbar_c.sum(axis=0)
        dum = ub - it["mx"]
        c_lo, c_hi = pb.channel_bounds()
        u_lo = np.full(h, pb.supply_temp_min_c)
        u_hi = np.full(h, pb.supply_temp_max_c)
        if pb.u_hold_c is not None:
            u_lo[0] = u_hi[0] = pb.u_hold_c
        m_lo, m_hi = np.full(h, -60.0), np.full(h, 60.0)
        if radius is None:                    # polish: V fixed, no trust region elsewhere
            v_lo = v_hi = vbar_c.copy()
        else:
            v_lo = np.maximum(c_lo, vbar_c - radius)
            v_hi = np.minimum(c_hi, vbar_c + radius)
            # u and m enter linearly for fixed V: their model error is only (V - Vbar)(u - ubar), so
            # their radius keeps a floor instead of shrinking with the flow radius
            du = max(radius * self.opt.u_scale_k_per_m3_s, self.opt.u_radius_floor_k)
            u_lo = np.maximum(u_lo, ub - du)
            u_hi = np.minimum(u_hi, ub + du)
            m_lo, m_hi = it["mx"] - du, it["mx"] + du
        nb = pb.new_block()
        hold_lo = np.where(nb[1:], -BIG, 0.0)
        hold_hi = np.where(nb[1:], BIG, 0.0)
        s_ub, w_ub = pb.spot_bounds()
        (clo0, chi0), (clo1, chi1) = pb.comfort_bounds_at(0), pb.comfort_bounds_at(1)
        clo, chi = np.stack([clo0, clo1], axis=-1), np.stack([chi0, chi1], axis=-1)   # (n, H, 2)
        zlo, zhi = [], []
        zocc = pb.zone_occupied()
        for z, ch in enumerate(pb.zone_channels):
            if len(ch) > 1:
                zlo.append(pb.zone_min_flow_occupied_m3_s[z] * zocc[z])
                zhi.append(np.full(h, pb.zone_max_flow_m3_s[z]))
        gh = pb.ahu_rho_sigma / pb.eta_heating
        gc = pb.ahu_rho_sigma / pb.eta_cooling
        vtan = np.empty((h, len(FAN_TANGENTS_M3_S) + 1))
        vtan[:, :-1] = FAN_TANGENTS_M3_S
        vtan[:, -1] = vtot
        return dict(vtan=vtan, 
            phi=mp.phi, psi=mp.psi, gu=mp.g_u, gs=mp.g_s, gv=gv, c0=c0, bn=mp.b_n, ls=mp.l_s, lc=mp.l_c,
            lsr=mp.l_s if pb.occupant_heat_comfort == "robust" else np.zeros_like(mp.l_s),
            T0=np.asarray(pb.t0_c, float), D0=np.zeros(n) if pb.single_region else np.asarray(pb.delta0_k, float),
            v_lo=v_lo, v_hi=v_hi, u_lo=u_lo, u_hi=u_hi, m_lo=m_lo, m_hi=m_hi, hold_lo=hold_lo, hold_hi=hold_hi,
            sig=sig, tex=t_out, vbar=vtot, dum=dum, s_ub=s_ub, w_ub=w_ub,
            clo=np.where(np.isfinite(clo), clo, -BIG), chi=np.where(np.isfinite(chi), chi, BIG),
            zlo=np.array(zlo).reshape(-1, h), zhi=np.array(zhi).reshape(-1, h), gh=gh, gc=gc,
            rmin=pb.recirc_min, rmax=pb.recirc_max, tmin=pb.room_temp_min_c, tmax=pb.room_temp_max_c,
            kf=pb.k_fan_kw_s2_m6, dt=pb.dt_h, qhe=np.asarray(pb.room_params["q_he"], float),
            Mc=pb.penalty_comfort_kwh_per_k, Ml=pb.penalty_limits_kwh_per_k,
        )

    def _push_pyomo(self, x: dict[str, np.ndarray]) -> None:
        """Update path "pyomo": write every mutable Param, then ``update_parameters``."""
        m = self.model
        n, h = self.n, self.h

        def put2(param, arr):
            for (i, k), pd in param.items():
                pd.value = float(arr[i, k])

        def put1(param, arr):
            for k, pd in param.items():
                pd.value = float(np.broadcast_to(arr, (h,))[k] if np.ndim(arr) else arr)
        for name in ("phi", "psi", "gu", "gs", "gv", "c0", "bn", "ls", "lc", "lsr"):
            put2(getattr(m, name), x[name])
        for name in ("clo", "chi"):
            for (i, k, e), pd in getattr(m, name).items():
                pd.value = float(x[name][i, k, e])
        put2(m.vtan, x["vtan"])
        put2(m.slb, np.zeros((n, h)))
        put2(m.sub, x["s_ub"])
        put2(m.wub, x["w_ub"])
        put2(m.vlb, x["v_lo"])
        put2(m.vub, x["v_hi"])
        for j in range(n):
            m.T0[j] = float(x["T0"][j])
            m.D0[j] = float(x["D0"][j])
            m.qhe[j] = float(x["qhe"][j])
        for name, key in (("ulb", "u_lo"), ("uub", "u_hi"), ("mlb", "m_lo"), ("mub", "m_hi"), ("sig", "sig"),
                          ("tex", "tex"), ("vbar", "vbar"), ("dum", "dum"), ("rmin", "rmin"), ("rmax", "rmax"),
                          ("gh", "gh"), ("gc", "gc"), ("kf", "kf"), ("dt", "dt")):
            put1(getattr(m, name), x[key])
        for k in range(1, h):
            m.hlo[k] = float(x["hold_lo"][k - 1])
            m.hhi[k] = float(x["hold_hi"][k - 1])
        zi = 0
        for z, ch in enumerate(self.zone_channels):
            if len(ch) > 1:
                for k in range(h):
                    m.zlo[z, k] = float(x["zlo"][zi, k])
                    m.zhi[z, k] = float(x["zhi"][zi, k])
                zi += 1
        m.tmin = x["tmin"]
        m.tmax = x["tmax"]
        m.Mc = x["Mc"]
        m.Ml = x["Ml"]
        self.solver.update_parameters()

    def _coeffs(self, group: str, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        """Write matrix entries of one group, skipping those equal to the value last written.

        highspy has no bulk coefficient update, so each entry is one ``changeCoeff`` call (~2 us);
        many entries do not change between SCP iterations (mixing rows unless the sign flips, the
        fixed fan tangents, dynamics where the flow did not move), so only the changed ones go in."""
        vals = np.asarray(vals, dtype=float).ravel()
        last = self._cache.get(group)
        if last is None or last.shape != vals.shape:
            idx = np.arange(vals.size)
        else:
            idx = np.flatnonzero(vals != last)
        if idx.size:
            cc = self.highs.changeCoeff
            for r_, c_, v_ in zip(rows[idx].tolist(), cols[idx].tolist(), vals[idx].tolist()):
                cc(r_, c_, v_)
        self._cache[group] = vals.copy()

    def _push_direct(self, x: dict[str, np.ndarray], first: bool) -> None:
        """Update path "direct": the same numbers written into the persistent HiGHS model."""
        hs, ix = self.highs, self.ix
        n, h = self.n, self.h
        if not hasattr(self, "_cache"):
            self._cache: dict[str, Any] = {}
        rT = ix["dynT"]
        for name, colkey in (("phi", "T_k"), ("psi", "D_k"), ("gu", "u_room"), ("gs", "S"), ("gv", "V_room")):
            self._coeffs("dyn-" + name, rT, ix[colkey], -x[name])
        c0 = x["c0"].ravel()
        hs.changeRowsBounds(len(rT), rT, c0, c0)
        lc = x["lc"].ravel()
        rD = ix["dynD"]
        hs.changeRowsBounds(len(rD), rD, lc, lc)
        if first:
            self._coeffs("dynD-bn", rD, ix["D_k"], -x["bn"])
            self._coeffs("dynD-ls", rD, ix["S"], -x["ls"])
            self._coeffs("dynDS-bn", ix["dynDS"], ix["DS_k"], -x["bn"])
            self._coeffs("dynDS-ls", ix["dynDS"], ix["S"], -x["lsr"])
        hs.changeRowsBounds(n, ix["initT"], x["T0"], x["T0"])
        hs.changeRowsBounds(n, ix["initD"], x["D0"], x["D0"])
        if h > 1:
            hs.changeRowsBounds(h - 1, ix["hold"], x["hold_lo"], x["hold_hi"])
        hs.changeColsBounds(ix["V"].size, ix["V"], x["v_lo"].ravel(), x["v_hi"].ravel())
        hs.changeColsBounds(h, ix["u"], x["u_lo"], x["u_hi"])
        hs.changeColsBounds(h, ix["mx"], x["m_lo"], x["m_hi"])
        if first:
            hs.changeColsBounds(n * h, ix["S"], np.zeros(n * h), x["s_ub"].ravel())
            hs.changeColsBounds(n * h, ix["w"], np.zeros(n * h), x["w_ub"].ravel())
            inf = np.full(n * h, np.inf)
            for key, lo, e in (("comfLo0", True, 0), ("comfLo1", True, 1), ("comfHi0", False, 0), ("comfHi1", False, 1)):
                b = x["clo" if lo else "chi"][:, :, e].ravel()
                if lo:
                    hs.changeRowsBounds(n * h, ix[key], b, inf)
                else:
                    hs.changeRowsBounds(n * h, ix[key], -inf, b)
            if ix["zone"].size:
                hs.changeRowsBounds(ix["zone"].size, ix["zone"], x["zlo"].ravel(), x["zhi"].ravel())
        # mixing rows: sig * (m - rmin Tret - (1 - rmin) Tex) >= 0 and sig * (rmax Tret + (1 - rmax) Tex - m) >= 0
        sig, tex = np.asarray(x["sig"], float), x["tex"]
        rmin, rmax = float(x["rmin"]), float(x["rmax"])
        wret = 0.5 / n
        mx = ix["mx"]
        self._coeffs("mixA-m", ix["mixA"], mx, sig)
        self._coeffs("mixB-m", ix["mixB"], mx, -sig)
        tr0 = np.stack(ix["T_room"], axis=0)            # (h, n) columns of T_k of each room
        tr1 = np.stack(ix["T_room1"], axis=0)
        rows_a = np.repeat(ix["mixA"], n)
        rows_b = np.repeat(ix["mixB"], n)
        sa = np.repeat(-sig * rmin * wret, n)
        sb = np.repeat(sig * rmax * wret, n)
        self._coeffs("mixA-T0", rows_a, tr0.ravel(), sa)
        self._coeffs("mixA-T1", rows_a, tr1.ravel(), sa)
        self._coeffs("mixB-T0", rows_b, tr0.ravel(), sb)
        self._coeffs("mixB-T1", rows_b, tr1.ravel(), sb)
        inf_h = np.full(h, np.inf)
        hs.changeRowsBounds(h, ix["mixA"], sig * (1.0 - rmin) * tex, inf_h)
        hs.changeRowsBounds(h, ix["mixB"], -sig * (1.0 - rmax) * tex, inf_h)
        # coil rows: qh - gh (vbar u - vbar m + dum V) >= -gh vbar dum ; qc - gc (vbar m - vbar u - dum V) >= gc vbar dum
        gh, gc = float(x["gh"]), float(x["gc"])
        vbar, dum = np.asarray(x["vbar"], float), np.asarray(x["dum"], float)
        rH, rC, cu = ix["heat"], ix["cool"], ix["u"]
        vch = ix["V_chan"]                                  # (nc, h)
        nc = vch.shape[0]
        self._coeffs("heat-u", rH, cu, -gh * vbar)
        self._coeffs("heat-m", rH, mx, gh * vbar)
        self._coeffs("cool-m", rC, mx, -gc * vbar)
        self._coeffs("cool-u", rC, cu, gc * vbar)
        self._coeffs("heat-V", np.tile(rH, nc), vch.ravel(), np.tile(-gh * dum, nc))
        self._coeffs("cool-V", np.tile(rC, nc), vch.ravel(), np.tile(gc * dum, nc))
        # fan tangents: pf - 2 kf vt V >= -kf vt^2
        kf = float(x["kf"])
        vt = x["vtan"]
        nt = vt.shape[1]
        rF = ix["fan"].reshape(h, nt)
        self._coeffs("fan-V", np.tile(rF.ravel(), nc), np.repeat(vch, nt, axis=1).ravel(),
                     np.tile((-2.0 * kf * vt).ravel(), nc))
        hs.changeRowsBounds(h * nt, ix["fan"], (-kf * vt * vt).ravel(), np.full(h * nt, np.inf))
        hs.changeRowsBounds(h, ix["heat"], -gh * vbar * dum, inf_h)
        hs.changeRowsBounds(h, ix["cool"], gc * vbar * dum, inf_h)

    def _sync_static_pyomo(self, pb: MpcProblem) -> None:
        """Constant objective data (dt, k_f, Q_he, penalties, limits) via the Pyomo path once."""
        x = self._numbers(pb, self._trivial_iterate(pb), None)
        self._push_pyomo(x)
        self._cache = {}            # the Pyomo path rewrote the matrix: the direct path must write everything

    # ------------------------------------------------------------------ solve
    def _trivial_iterate(self, pb: MpcProblem) -> dict[str, Any]:
        c_lo, c_hi = pb.channel_bounds()
        v = np.clip(np.full_like(c_lo, 0.05), c_lo, c_hi)
        u = np.full(pb.horizon, 22.0 if pb.u_hold_c is None else pb.u_hold_c)
        return self._iterate_from_plan(pb, Plan(v, u, np.zeros((pb.n_rooms, pb.horizon))))

    @staticmethod
    def _free_u_where_no_flow(pb: MpcProblem, plan: Plan) -> Plan:
        """Re-seat u of every hour block without any flow where a flow would be useful.

        Where V = 0 the value of u changes nothing, but it sets the LP's linearisation: the flow's
        effect on the rooms is rho sigma (u - T) and on the coil power rho sigma |u - m| / eta, both
        linear in u with the slope at the iterate. An arbitrary u (12 degC left from a cooling hour
        in winter, or kept from a hot afternoon at night) makes every flow look useless, and the LP
        cannot see that u and V together help: this is a saddle of the bilinear model at V = 0. The
        block's u is therefore moved to the value that makes a flow most useful for what the rooms
        need at the iterate (the objective of the plan is unchanged):

        * rooms below the lower edge of their comfort band (heating): u = u_max;
        * otherwise (cooling): u = T_ex if the outdoor air is cooler than the rooms (free cooling:
          u = T_mx at r = 0 costs no coil power), else u_min.
        """
        u = np.asarray(plan.supply_temp_c, float).copy()
        vt = np.asarray(plan.flow_m3_s, float).sum(axis=0)
        nb = pb.new_block().copy()
        held = not nb[0]
        nb[0] = True
        block = np.cumsum(nb) - 1
        tex = np.asarray(pb.t_out_c, float)
        empty = [b for b in range(int(block[-1]) + 1) if not (b == 0 and held) and np.all(vt[block == b] <= 1e-9)]
        if not empty:
            return plan
        t, _ = simulate(np.asarray(pb.t0_c, float), np.asarray(pb.delta0_k, float), room_flows(pb, plan.flow_m3_s), u,
                        np.asarray(plan.heater_duty, float), tex, pb.occ(), pb.params(), n_sub=pb.n_sub, tau_s=pb.tau_s,
                        single_region=pb.single_region)
        t_low = float(np.mean(pb.t_low_c))
        for b in empty:
            ks = np.flatnonzero(block == b)
            t_room = float(t[:, ks + 1].mean())
            t_ex = float(tex[ks].mean())
            if t_room < t_low:
                val = pb.supply_temp_max_c
            elif t_ex < t_room:
                val = t_ex
            else:
                val = pb.supply_temp_min_c
            u[ks] = float(np.clip(val, pb.supply_temp_min_c, pb.supply_temp_max_c))
        return Plan(plan.flow_m3_s, u, plan.heater_duty)

    def _iterate_from_plan(self, pb: MpcProblem, plan: Plan) -> dict[str, Any]:
        plan = self._free_u_where_no_flow(pb, plan)
        ev = evaluate(pb, Plan(plan.flow_m3_s, plan.supply_temp_c, plan.heater_duty))
        t_ret = 0.5 * (ev.t_c[:, :-1] + ev.t_c[:, 1:]).mean(axis=0)
        _, t_mx = best_mixing(pb, np.asarray(plan.supply_temp_c, float), t_ret, np.asarray(pb.t_out_c, float))
        return dict(V=np.asarray(plan.flow_m3_s, float), u=np.asarray(plan.supply_temp_c, float),
                    S=np.asarray(plan.heater_duty, float), T=ev.t_c, D=ev.delta_k, mx=t_mx, ev=ev)

    def _sanitize(self, pb: MpcProblem, plan: Plan) -> Plan:
        """Project a warm-start plan onto the bounds (flows, u, hold, SPOT)."""
        c_lo, c_hi = pb.channel_bounds()
        v = np.clip(np.asarray(plan.flow_m3_s, float), c_lo, c_hi)
        u = np.clip(np.asarray(plan.supply_temp_c, float), pb.supply_temp_min_c, pb.supply_temp_max_c).copy()
        if pb.u_hold_c is not None:
            u[0] = pb.u_hold_c
        nb = pb.new_block()
        for k in range(1, pb.horizon):
            if not nb[k]:
                u[k] = u[k - 1]
        s_ub, _ = pb.spot_bounds()
        s = np.clip(np.asarray(plan.heater_duty, float), 0.0, s_ub)
        return Plan(v, u, s)

    def _run_qp(self, time_left_s: float = 1e9) -> tuple[bool, str, float]:
        # HiGHS compares time_limit with the CUMULATIVE run time of this Highs object (all earlier
        # run() calls; ERGO-Code/HiGHS issues #1331, #1477), so the limit is offset by getRunTime().
        # Without the offset, every solve after ~time_budget_s of total HiGHS time hit kTimeLimit.
        self.highs.setOptionValue("time_limit", float(self.highs.getRunTime()) + max(float(time_left_s), 1e-3))
        t0 = time.perf_counter()
        self.highs.run()
        st = self.highs.getModelStatus()
        self.lp_count += 1
        self.simplex_count += int(self.highs.getInfo().simplex_iteration_count)
        dt = time.perf_counter() - t0
        ok = st == highspy.HighsModelStatus.kOptimal
        if not ok:
            # numerical trouble after many in-place updates: drop the basis and re-solve once
            self.highs.clearSolver()
            self.highs.run()
            self.simplex_count += int(self.highs.getInfo().simplex_iteration_count)
            st = self.highs.getModelStatus()
            ok = st == highspy.HighsModelStatus.kOptimal
            dt = time.perf_counter() - t0
        return ok, str(st), dt

    def _read(self, pb: MpcProblem) -> tuple[dict[str, np.ndarray], float]:
        sol = np.asarray(self.highs.getSolution().col_value)
        ix = self.ix
        n, h = self.n, self.h
        out = dict(V=sol[ix["V"]].reshape(len(self.channel_rooms), h), u=sol[ix["u"]], S=sol[ix["S"]].reshape(n, h),
                   w=sol[ix["w"]].reshape(n, h), mx=sol[ix["mx"]], T=sol[ix["T_all"]].reshape(n, h + 1),
                   D=sol[ix["D_all"]].reshape(n, h + 1))
        return out, float(self.highs.getInfo().objective_function_value)

    def _polish(self, pb: MpcProblem, it: dict, merit: float, first: bool = False) -> tuple[dict, float, float]:
        """Exact LP in (u, m, S, w, states) for the iterate's fixed flows; keep it if not worse."""
        x = self._numbers(pb, it, None)
        if self.opt.update == "direct":
            self._push_direct(x, first)
        else:
            self._push_pyomo(x)
        ok, _, dt = self._run_qp()
        if ok:
            sol, _ = self._read(pb)
            cand = self._iterate_from_plan(pb, Plan(it["V"], sol["u"], sol["S"]))
            if cand["ev"].objective <= merit + 1e-9 * max(1.0, abs(merit)):
                return cand, cand["ev"].objective, dt
        return it, merit, dt

    def solve(self, pb: MpcProblem, warm: Plan | None = None) -> ScpResult:
        """Solve one instance; ``warm`` is the initial iterate (e.g. the previous plan shifted)."""
        if not self.matches(pb):
            raise ValueError("problem structure differs from the one this solver was built for")
        t_start = time.perf_counter()
        o = self.opt
        highs_s = 0.0
        self.lp_count = self.simplex_count = 0
        if not getattr(self, "_static_done", False) or self.opt.update == "pyomo":
            self._sync_static_pyomo(pb)
            self._static_done = True
        first = True
        it = self._iterate_from_plan(pb, self._sanitize(pb, warm)) if warm is not None else self._trivial_iterate(pb)
        merit = it["ev"].objective
        history = [merit]
        if o.polish_first:
            it, merit, dt = self._polish(pb, it, merit, first=first)
            first = False            # the polish push wrote the static rows (comfort, zone, SPOT bounds)
            highs_s += dt
            history.append(merit)
        radius = o.radius_init
        status = "max-iter"
        n_qp = 0
        k_it = 0
        for k_it in range(1, o.max_iter + 1):
            if time.perf_counter() - t_start > o.time_budget_s:
                status = "time-budget"
                break
            x = self._numbers(pb, it, radius)
            if o.update == "direct":
                self._push_direct(x, first)
            else:
                self._push_pyomo(x)
            first = False
            ok, st, dt = self._run_qp(o.time_budget_s - (time.perf_counter() - t_start))
            highs_s += dt
            n_qp += 1
            if not ok:
                radius *= 0.25
                if radius < o.radius_min:
                    status = f"solver-error: {st}"
                    break
                continue
            sol, model_obj = self._read(pb)
            predicted = merit - model_obj
            if predicted <= o.tol_rel * abs(merit) + o.tol_abs:
                status = "ok"
                break
            cand = self._iterate_from_plan(pb, Plan(sol["V"], sol["u"], sol["S"]))
            actual = merit - cand["ev"].objective
            ratio = actual / predicted
            if o.soc and ratio < o.soc_below_ratio:
                # Second-order correction. The LP rides the comfort edge with its linearised states, so a
                # good flow step is often rejected for a few hundredths of a kelvin of true violation
                # (x M_c = 100 kWh/K). With the candidate's flows fixed the model is exact: re-solve
                # (u, m, S, w) for them and judge that point instead.
                cand2, merit2, dt = self._polish(pb, cand, np.inf)
                highs_s += dt
                n_qp += 1
                if merit2 < cand["ev"].objective:
                    cand = cand2
                    actual = merit - merit2
                    ratio = actual / predicted
            if self.debug:
                print(f"it {k_it} radius {radius:.4g} pred {predicted:.4g} act {actual:.4g} ratio {ratio:.3f} "
                      f"dV {np.max(np.abs(sol['V'] - it['V'])):.3g} du {np.max(np.abs(sol['u'] - it['u'])):.3g}")
            if ratio >= o.accept_ratio:
                step = max(np.max(np.abs(sol["V"] - it["V"])), 0.0)
                it, merit = cand, cand["ev"].objective
                history.append(merit)
                if o.polish_every:
                    it, merit, dt = self._polish(pb, it, merit)
                    highs_s += dt
                    n_qp += 1
                if ratio >= o.good_ratio and step >= 0.9 * radius:
                    radius = min(2.0 * radius, o.radius_max)
                elif ratio < 0.25:
                    radius *= 0.5
            else:
                radius *= 0.25
            if radius < o.radius_min:
                status = "ok"
                break
        if o.polish and not status.startswith("solver-error"):
            it, merit, dt = self._polish(pb, it, merit)
            highs_s += dt
            n_qp += 1
            history.append(merit)
        plan = Plan(it["V"], it["u"], it["S"], recirc=it["ev"].recirc, fan_effect_pmv=it["ev"].fan_effect_pmv)
        return ScpResult(lp_solves=self.lp_count, simplex_iterations=self.simplex_count,
                         plan=plan, evaluation=it["ev"], status=status, iterations=k_it, qp_solves=n_qp,
                         wall_s=time.perf_counter() - t_start, highs_s=highs_s, history=history)
