"""The SCP subproblem declared in Pyomo: the model ``lp.py`` assembles directly (docs/mpc.md §2-3).

``PyomoLp(structure, layout)`` builds one ``ConcreteModel`` per problem structure with a mutable
``Param`` for every number of ``lp.LpNumbers`` and attaches it to Pyomo's persistent HiGHS
interface. ``lp_arrays(numbers)`` sets the Params, lets Pyomo write the coefficients into HiGHS
(``update_parameters``) and reads the LP back in the column and row order of ``layout``, so the
solver can run on either path (``ScpOptions.assembly``); ``tests/mpc/test_lp.py`` checks that
both give the same LP. This path costs a Python call per coefficient and is meant for
verification, not for campaigns.

Infinite bounds are written as +-1e30 (HiGHS reads |x| >= 1e20 as infinite).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pyomo.environ as pyo
from pyomo.contrib.solver.solvers.highs import Highs
from scipy.sparse import csc_matrix

from thermalsim.control.mpc.lp import FAN_TANGENTS_M3_S, HighsLpArrays, LpLayout, LpNumbers
from thermalsim.control.mpc.problem import MpcProblem
from thermalsim.physics.comfort import P1

HUGE = 1e30
HIGHS_INF = 1e20


def _finite(a: np.ndarray | float) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=float), -HUGE, HUGE)


class PyomoLp:
    """The declared model of one problem structure (``layout``) and its translation to HiGHS."""

    def __init__(self, structure: MpcProblem, layout: LpLayout):
        self.layout = layout
        self.room_channel = structure.room_channel()
        self.model = self._build()
        self.solver = Highs()
        self.solver.config.load_solutions = False
        self.solver.config.solver_options = {"output_flag": False}
        self.solver.set_instance(self.model)
        self.solver._solver_model.setOptionValue("output_flag", False)
        self._maps()

    # ------------------------------------------------------------------ declaration
    def _build(self) -> pyo.ConcreteModel:
        lay = self.layout
        n, h = lay.n, lay.h
        nc = len(lay.channel_rooms)
        rc = self.room_channel
        m = pyo.ConcreteModel(name="thermalsim-mpc-lp")
        J, K, P, C = range(n), range(h), range(h + 1), range(nc)
        mut = dict(mutable=True, initialize=0.0)
        comfort_idx = [(j, p) for j in J for p in P] if lay.merged_comfort else \
            [(j, k, e) for j in J for k in K for e in (0, 1)]
        m.CI = pyo.Set(initialize=comfort_idx, dimen=2 if lay.merged_comfort else 3)
        # parameters: one per number of LpNumbers
        for name in ("phi", "psi", "gu", "gs", "gv", "rhs_dyn", "bn", "ls"):
            setattr(m, name, pyo.Param(J, K, **mut))
        m.t0 = pyo.Param(J, **mut)
        for name in ("vlo", "vhi", "vcost"):
            setattr(m, name, pyo.Param(C, K, **mut))
        for name in ("ulo", "uhi", "mlo", "mhi", "mixA_m", "mixA_T", "mixA_rhs", "mixB_m", "mixB_T", "mixB_rhs",
                     "heat_u", "heat_m", "heat_V", "heat_rhs", "cool_u", "cool_m", "cool_V", "cool_rhs"):
            setattr(m, name, pyo.Param(K, **mut))
        m.hlo = pyo.Param(range(1, h), **mut)
        m.hhi = pyo.Param(range(1, h), **mut)
        if lay.move_blocking:
            m.vhlo = pyo.Param(C, range(1, h), **mut)
            m.vhhi = pyo.Param(C, range(1, h), **mut)
            if lay.heater:
                m.shlo = pyo.Param(J, range(1, h), **mut)
                m.shhi = pyo.Param(J, range(1, h), **mut)
        m.NT = pyo.Set(initialize=range(len(FAN_TANGENTS_M3_S) + 1))
        m.fan_V = pyo.Param(K, m.NT, **mut)
        m.fan_rhs = pyo.Param(K, m.NT, **mut)
        mz = lay.multi_zones
        m.zlo = pyo.Param(range(len(mz)), K, **mut)
        m.zhi = pyo.Param(range(len(mz)), K, **mut)
        m.sub = pyo.Param(J, K, **mut)
        m.wub = pyo.Param(J, K, **mut)
        m.scost = pyo.Param(J, K, **mut)
        for name in ("clo", "chi", "scl_ub", "sch_ub", "scl_cost", "sch_cost"):
            setattr(m, name, pyo.Param(m.CI, **mut))
        for name in ("sll_ub", "slh_ub", "sll_cost", "slh_cost"):
            setattr(m, name, pyo.Param(J, P, **mut))
        m.llo = pyo.Param(J, range(1, h + 1), **mut)
        m.lhi = pyo.Param(J, range(1, h + 1), **mut)
        m.dt = pyo.Param(**mut)
        m.Ml = pyo.Param(**mut)
        m.offset = pyo.Param(**mut)
        # variables
        m.T = pyo.Var(J, P, bounds=lambda mm, j, p: (mm.t0[j], mm.t0[j]) if p == 0 else (None, None))
        if lay.heater:
            m.H = pyo.Var(J, P, bounds=lambda mm, j, p: (0.0, 0.0) if p == 0 else (None, None))
            m.S = pyo.Var(J, K, bounds=lambda mm, j, k: (0.0, mm.sub[j, k]))
        m.V = pyo.Var(C, K, bounds=lambda mm, c, k: (mm.vlo[c, k], mm.vhi[c, k]))
        m.u = pyo.Var(K, bounds=lambda mm, k: (mm.ulo[k], mm.uhi[k]))
        m.mx = pyo.Var(K, bounds=lambda mm, k: (mm.mlo[k], mm.mhi[k]))
        m.qh = pyo.Var(K, bounds=(0.0, None))
        m.qc = pyo.Var(K, bounds=(0.0, None))
        if lay.fan_tangent_rows:
            m.pf = pyo.Var(K, bounds=(0.0, None))
        if lay.fan:
            m.w = pyo.Var(J, K, bounds=lambda mm, j, k: (0.0, mm.wub[j, k]))
        m.scl = pyo.Var(m.CI, bounds=lambda mm, *i: (0.0, mm.scl_ub[i]))
        m.sch = pyo.Var(m.CI, bounds=lambda mm, *i: (0.0, mm.sch_ub[i]))
        if lay.merged_limits:
            m.sll = pyo.Var(J, P, bounds=lambda mm, j, p: (0.0, mm.sll_ub[j, p]))
            m.slh = pyo.Var(J, P, bounds=lambda mm, j, p: (0.0, mm.slh_ub[j, p]))
        else:
            m.sl = pyo.Var(J, range(1, h + 1), bounds=(0.0, None))
        heater = lay.heater

        # constraints (the rows of lp.py, same names)
        def dyn_t(mm, j, k):
            e = (mm.T[j, k + 1] - mm.phi[j, k] * mm.T[j, k] - mm.gu[j, k] * mm.u[k]
                 - mm.gv[j, k] * mm.V[int(rc[j]), k])
            if heater:
                e = e - mm.psi[j, k] * mm.H[j, k] - mm.gs[j, k] * mm.S[j, k]
            return e == mm.rhs_dyn[j, k]
        m.dynT = pyo.Constraint(J, K, rule=dyn_t)
        if heater:
            m.dynH = pyo.Constraint(J, K, rule=lambda mm, j, k: (
                mm.H[j, k + 1] - mm.bn[j, k] * mm.H[j, k] - mm.ls[j, k] * mm.S[j, k] == 0.0))
        m.hold = pyo.Constraint(range(1, h), rule=lambda mm, k: pyo.inequality(mm.hlo[k], mm.u[k] - mm.u[k - 1], mm.hhi[k]))
        if lay.move_blocking:       # flows (and heater duty) held within a block (docs/mpc.md §3, move-blocking)
            m.vhold = pyo.Constraint(C, range(1, h), rule=lambda mm, c, k: pyo.inequality(
                mm.vhlo[c, k], mm.V[c, k] - mm.V[c, k - 1], mm.vhhi[c, k]))
            if heater:
                m.shold = pyo.Constraint(J, range(1, h), rule=lambda mm, j, k: pyo.inequality(
                    mm.shlo[j, k], mm.S[j, k] - mm.S[j, k - 1], mm.shhi[j, k]))
        t_sum = {k: sum(m.T[j, k] + m.T[j, k + 1] for j in J) for k in K}
        m.mixA = pyo.Constraint(K, rule=lambda mm, k: mm.mixA_m[k] * mm.mx[k] + mm.mixA_T[k] * t_sum[k] >= mm.mixA_rhs[k])
        m.mixB = pyo.Constraint(K, rule=lambda mm, k: mm.mixB_m[k] * mm.mx[k] + mm.mixB_T[k] * t_sum[k] >= mm.mixB_rhs[k])
        v_tot = {k: sum(m.V[c, k] for c in C) for k in K}
        m.heat = pyo.Constraint(K, rule=lambda mm, k: (
            mm.qh[k] + mm.heat_u[k] * mm.u[k] + mm.heat_m[k] * mm.mx[k] + mm.heat_V[k] * v_tot[k] >= mm.heat_rhs[k]))
        m.cool = pyo.Constraint(K, rule=lambda mm, k: (
            mm.qc[k] + mm.cool_u[k] * mm.u[k] + mm.cool_m[k] * mm.mx[k] + mm.cool_V[k] * v_tot[k] >= mm.cool_rhs[k]))
        if lay.fan_tangent_rows:
            m.fan = pyo.Constraint(K, m.NT, rule=lambda mm, k, i: mm.pf[k] + mm.fan_V[k, i] * v_tot[k] >= mm.fan_rhs[k, i])
        m.zone = pyo.Constraint(range(len(mz)), K, rule=lambda mm, zi, k: pyo.inequality(
            mm.zlo[zi, k], sum(mm.V[c, k] for c in lay.zone_channels[mz[zi]]), mm.zhi[zi, k]))

        def grid(i):
            return i[1] if lay.merged_comfort else i[1] + i[2]

        def c_lo(mm, *i):
            j, p = i[0], grid(i)
            e = mm.T[j, p] + mm.scl[i]
            if heater and not lay.robust:
                e = e + mm.H[j, p]
            if lay.fan:
                e = e - mm.w[j, i[1]] / P1
            if lay.merged_limits:
                e = e + mm.sll[j, p]
            return e >= mm.clo[i]

        def c_hi(mm, *i):
            j, p = i[0], grid(i)
            e = mm.T[j, p] - mm.sch[i]
            if heater:
                e = e + mm.H[j, p]
            if lay.fan:
                e = e - mm.w[j, i[1]] / P1
            if lay.merged_limits:
                e = e - mm.slh[j, p]
            return e <= mm.chi[i]
        m.cLo = pyo.Constraint(m.CI, rule=c_lo)
        m.cHi = pyo.Constraint(m.CI, rule=c_hi)
        if not lay.merged_limits:
            m.lLo = pyo.Constraint(J, range(1, h + 1), rule=lambda mm, j, p: mm.T[j, p] + mm.sl[j, p] >= mm.llo[j, p])
            m.lHi = pyo.Constraint(J, range(1, h + 1), rule=lambda mm, j, p: (
                mm.T[j, p] + (mm.H[j, p] if heater else 0.0) - mm.sl[j, p] <= mm.lhi[j, p]))
        obj = sum(m.dt * m.qh[k] + m.dt * m.qc[k] for k in K) + sum(m.vcost[c, k] * m.V[c, k] for c in C for k in K)
        if lay.fan_tangent_rows:
            obj = obj + sum(m.dt * m.pf[k] for k in K)
        if heater:
            obj = obj + sum(m.scost[j, k] * m.S[j, k] for j in J for k in K)
        obj = obj + sum(m.scl_cost[i] * m.scl[i] + m.sch_cost[i] * m.sch[i] for i in comfort_idx)
        if lay.merged_limits:
            obj = obj + sum(m.sll_cost[j, p] * m.sll[j, p] + m.slh_cost[j, p] * m.slh[j, p] for j in J for p in P)
        else:
            obj = obj + m.Ml * sum(m.sl[j, p] for j in J for p in range(1, h + 1))
        m.obj = pyo.Objective(expr=obj + m.offset, sense=pyo.minimize)
        return m

    # ------------------------------------------------------------------ numbers -> params
    def _set_all(self, values: dict[str, np.ndarray]) -> None:
        m = self.model
        for name, arr in values.items():
            param = getattr(m, name)
            if param.is_indexed():
                flat = np.asarray(arr, dtype=float).ravel()
                keys = list(param.keys())
                if len(keys) != flat.size:  # pragma: no cover - a declaration bug
                    raise RuntimeError(f"parameter {name}: {flat.size} values for {len(keys)} entries")
                for idx, v in zip(keys, flat.tolist()):
                    param[idx] = v
            else:
                param.set_value(float(arr))

    def _params(self, x: LpNumbers) -> dict[str, np.ndarray]:
        lay = self.layout
        n, h = lay.n, lay.h
        nc = len(lay.channel_rooms)
        sig = np.asarray(x.sig, float)
        w_ret = 0.5 / n
        vals: dict[str, Any] = {
            "phi": x.phi, "psi": x.psi, "gu": x.g_u, "gs": x.g_s, "gv": x.g_v, "rhs_dyn": x.rhs_dyn, "bn": x.b_n,
            "ls": x.l_s, "t0": x.t0_c, "vlo": x.v_lo, "vhi": x.v_hi,
            "vcost": (np.zeros((nc, h)) if lay.fan_tangent_rows
                      else np.broadcast_to(x.dt_h * 2.0 * x.k_fan * x.v_bar_total[None, :], (nc, h))),
            "ulo": x.u_lo, "uhi": x.u_hi, "mlo": x.m_lo, "mhi": x.m_hi, "hlo": x.hold_lo, "hhi": x.hold_hi,
            "mixA_m": sig, "mixA_T": -sig * x.r_min * w_ret, "mixA_rhs": sig * (1.0 - x.r_min) * x.t_out_c,
            "mixB_m": -sig, "mixB_T": sig * x.r_max * w_ret, "mixB_rhs": -sig * (1.0 - x.r_max) * x.t_out_c,
            "heat_u": -x.g_heat * x.v_bar_total, "heat_m": x.g_heat * x.v_bar_total, "heat_V": -x.g_heat * x.du_bar,
            "heat_rhs": -x.g_heat * x.v_bar_total * x.du_bar,
            "cool_u": x.g_cool * x.v_bar_total, "cool_m": -x.g_cool * x.v_bar_total, "cool_V": x.g_cool * x.du_bar,
            "cool_rhs": x.g_cool * x.v_bar_total * x.du_bar,
            "fan_V": -2.0 * x.k_fan * x.v_tangent, "fan_rhs": -x.k_fan * x.v_tangent ** 2,
            "zlo": x.zone_lo, "zhi": x.zone_hi, "sub": x.heater_ub, "wub": x.fan_ub,
            "scost": np.broadcast_to(x.dt_h * x.q_he_kw[:, None], (n, h)),
            "clo": x.comfort_lo, "chi": x.comfort_hi, "scl_ub": x.comfort_slack_ub[0], "sch_ub": x.comfort_slack_ub[1],
            "scl_cost": x.comfort_slack_cost[0], "sch_cost": x.comfort_slack_cost[1],
            "llo": x.limit_lo, "lhi": x.limit_hi, "dt": x.dt_h, "Ml": x.penalty_limits,
            "offset": 0.0 if lay.fan_tangent_rows else -x.dt_h * x.k_fan * float(np.sum(x.v_bar_total ** 2)),
        }
        if lay.move_blocking:
            vals.update({"vhlo": x.vhold_lo, "vhhi": x.vhold_hi})
            if lay.heater:
                vals.update({"shlo": x.shold_lo, "shhi": x.shold_hi})
        if lay.merged_limits:
            assert x.limit_slack_ub is not None and x.limit_slack_cost is not None   # merged limits carry them
            vals.update({"sll_ub": x.limit_slack_ub[0], "slh_ub": x.limit_slack_ub[1],
                         "sll_cost": x.limit_slack_cost[0], "slh_cost": x.limit_slack_cost[1]})
        return {k: _finite(v) for k, v in vals.items()}

    # ------------------------------------------------------------------ HiGHS side
    def _maps(self) -> None:
        """Column / row of the persistent HiGHS model for every column / row of ``layout``."""
        lay, m = self.layout, self.model
        vmap = self.solver._pyomo_var_to_solver_var_map
        cmap = self.solver._pyomo_con_to_solver_con_map
        col = np.full(lay.n_cols, -1, dtype=np.int64)
        row = np.full(lay.n_rows, -1, dtype=np.int64)
        var_of = {"T": m.T, "V": m.V, "u": m.u, "m": m.mx, "qh": m.qh, "qc": m.qc, "scl": m.scl, "sch": m.sch}
        for name, comp in (("H", "H"), ("S", "S"), ("w", "w"), ("pf", "pf"), ("sll", "sll"), ("slh", "slh")):
            if name in lay.cols:
                var_of[name] = getattr(m, comp)
        if "sl" in lay.cols:
            var_of["sl"] = m.sl
        for name, idx in lay.cols.items():
            comp = var_of[name]
            offset = 1 if name == "sl" else 0
            for pos, flat in zip(np.ndindex(idx.shape), idx.ravel()):
                key = pos[0] if len(pos) == 1 else (pos[0], pos[1] + offset, *pos[2:])
                col[flat] = vmap[id(comp[key])]
        con_of = {name: getattr(m, name) for name in lay.rows if idx_size(lay.rows[name])}
        for name, idx in lay.rows.items():
            if idx.size == 0:
                continue
            comp = con_of[name]
            for pos, flat in zip(np.ndindex(idx.shape), idx.ravel()):
                if name == "hold":
                    key = pos[0] + 1
                elif name in ("lLo", "lHi", "vhold", "shold"):
                    key = (pos[0], pos[1] + 1)
                else:
                    key = pos[0] if len(pos) == 1 else pos
                row[flat] = cmap[comp[key]]
        if (col < 0).any() or (row < 0).any():  # pragma: no cover - a declaration bug
            raise RuntimeError("the Pyomo model and the LP layout do not have the same columns and rows")
        self.col_of, self.row_of = col, row

    def lp_arrays(self, x: LpNumbers) -> HighsLpArrays:
        """The LP of ``x`` as Pyomo writes it into HiGHS, in the layout's column and row order."""
        self._set_all(self._params(x))
        self.solver.update_parameters()
        lp = self.solver._solver_model.getLp()
        a = csc_matrix((np.asarray(lp.a_matrix_.value_), np.asarray(lp.a_matrix_.index_),
                        np.asarray(lp.a_matrix_.start_)), shape=(lp.num_row_, lp.num_col_))
        a = a[self.row_of, :][:, self.col_of].tocsc()
        a.sort_indices()

        def inf(v: np.ndarray) -> np.ndarray:
            v = np.asarray(v, dtype=float)
            return np.where(v >= HIGHS_INF, np.inf, np.where(v <= -HIGHS_INF, -np.inf, v))
        return HighsLpArrays(
            offset=float(lp.offset_), col_cost=np.asarray(lp.col_cost_)[self.col_of],
            col_lower=inf(np.asarray(lp.col_lower_)[self.col_of]), col_upper=inf(np.asarray(lp.col_upper_)[self.col_of]),
            row_lower=inf(np.asarray(lp.row_lower_)[self.row_of]), row_upper=inf(np.asarray(lp.row_upper_)[self.row_of]),
            a_start=a.indptr.astype(np.int32), a_index=a.indices.astype(np.int32), a_value=a.data.astype(float))


def idx_size(a: np.ndarray) -> int:
    return int(np.asarray(a).size)
