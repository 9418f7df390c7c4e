"""Reference solution of the same MPC problem with IPOPT (CasADi), for tests and benchmarks only.

The NLP is ``problem.py``'s problem written directly (docs/mpc.md §4: it is nonconvex,
so compare against the best of several starts):

    min  sum_k dt_h [ rho sigma V_k (u_k - T_cu,k)/eta_h + rho sigma V_k (T_mx,k - T_cu,k)/eta_c
                      + k_f V_k^2 + sum_j Q_he S_jk ] + M_c sum slacks + M_l sum limit slacks
    s.t. x_{k+1} = F(x_k, v_k, u_k, S_k)      (composed 30-s Euler map, dynamics.py, as CasADi)
         T_cu,k <= u_k,  T_cu,k <= T_mx,k = r_k T_ret,k + (1 - r_k) T_ex,k      (Eq. 2's min)
         comfort, room limits, equipment bounds, u hold within the hour (as in problem.py)

Variables: channel flows, one u per hour block, r, T_cu, heater duty, fan effect, states,
slacks. Solved with casadi.nlpsol("ipopt") (MUMPS, exact Hessian).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from thermalsim.control.mpc.problem import Evaluation, MpcProblem, Plan, evaluate
from thermalsim.physics.comfort import P1


@dataclass
class IpoptResult:
    plan: Plan
    evaluation: Evaluation
    ipopt_objective: float
    status: str
    success: bool
    wall_s: float
    iterations: int
    start: str


def _interval_map_casadi(pb: MpcProblem, j: int) -> ca.Function:
    """CasADi function (T, D, v, u, S, T_ex, O) -> (T_N, D_N) for room j (exact 20-substep map)."""
    rp = {k: float(pb.room_params[k][j]) for k in pb.room_params}
    t, d, v, u, s, tex, o = (ca.SX.sym(n) for n in ("T", "D", "v", "u", "S", "tex", "o"))
    tau, n = pb.tau_s, pb.n_sub
    rs, c = rp["rho_sigma"], rp["c_room"]
    tn, dn = t, d
    for _ in range(n):   # literally the plant's forward-Euler steps (conserving form / Eq. 1)
        if pb.single_region:
            tn = tn + tau / c * (rs * v * (u - tn) + rp["alpha_ex"] * (tex - tn) + (rp["q_ap"] + rp["q_oc"]) * o)
            dn = 0 * dn
        else:
            coupling = rp["alpha_in"] * dn
            t_next = tn + tau / c * (rs * v * (u - tn) + rp["alpha_ex"] * (tex - tn) + rp["q_ap"] * o + coupling)
            dn = dn + tau / rp["c_oc"] * (rp["q_oc"] * o + rp["q_he"] * s - coupling)
            tn = t_next
    return ca.Function(f"F{j}", [t, d, v, u, s, tex, o], [ca.simplify(tn), ca.simplify(dn)])


class IpoptReference:
    """Builds the NLP of one instance once; ``solve(start)`` runs IPOPT from a given start."""

    def __init__(self, pb: MpcProblem, ipopt_options: dict | None = None):
        self.pb = pb
        n, h, nc = pb.n_rooms, pb.horizon, pb.n_channels
        nb = pb.new_block()
        nb[0] = True
        self.block_of = np.cumsum(nb) - 1
        n_blocks = int(self.block_of[-1]) + 1
        occ = pb.occ()
        tex = np.asarray(pb.t_out_c, float)
        V = ca.MX.sym("V", nc, h)
        U = ca.MX.sym("U", n_blocks)
        R = ca.MX.sym("R", h)
        TCU = ca.MX.sym("TCU", h)
        S = ca.MX.sym("S", n, h)
        W = ca.MX.sym("W", n, h)
        T = ca.MX.sym("T", n, h)        # states at p = 1..H
        D = ca.MX.sym("D", n, h)
        SCL = ca.MX.sym("SCL", n, 2 * h)
        SCH = ca.MX.sym("SCH", n, 2 * h)
        SL = ca.MX.sym("SL", n, h)
        self.blocks = [V, U, R, TCU, S, W, T, D, SCL, SCH, SL]
        share = pb.room_share()
        rc = pb.room_channel()
        u_k = ca.vertcat(*[U[int(b)] for b in self.block_of]).T          # 1 x H
        t0 = ca.DM(np.asarray(pb.t0_c, float))
        d0 = ca.DM(np.zeros(n) if pb.single_region else np.asarray(pb.delta0_k, float))
        t_all = ca.horzcat(t0, T)
        d_all = ca.horzcat(d0, D)
        g, lbg, ubg = [], [], []
        for j in range(n):
            f = _interval_map_casadi(pb, j).map(h)
            vj = V[int(rc[j]), :] * share[j]
            tn, dn = f(t_all[j, :h], d_all[j, :h], vj, u_k, S[j, :], ca.DM(tex).T, ca.DM(occ[j]).T)
            g += [T[j, :] - tn, D[j, :] - dn]
            lbg += [np.zeros(h)] * 2
            ubg += [np.zeros(h)] * 2
        t_ret = ca.sum1(t_all[:, :h] + t_all[:, 1:]) * (0.5 / n)           # 1 x H
        t_mx = R.T * t_ret + (1 - R.T) * ca.DM(tex).T
        g += [TCU.T - u_k, TCU.T - t_mx]
        lbg += [np.full(h, -np.inf)] * 2
        ubg += [np.zeros(h)] * 2
        rows_occ = np.isfinite(pb.comfort_bounds()[0])
        t_oc = t_all + d_all
        ds = ca.MX.zeros(n, h + 1)           # heater part of Delta (robust lower comfort bound)
        if pb.occupant_heat_comfort == "robust" and not pb.single_region:
            from thermalsim.control.mpc.dynamics import interval_map
            mp = interval_map(np.zeros((n, h)), tex[None, :], occ, pb.params(), n_sub=pb.n_sub, tau_s=pb.tau_s)
            cols = [ca.DM.zeros(n, 1)]
            for k in range(h):
                cols.append(ca.DM(mp.b_n[:, k]) * cols[-1] + ca.DM(mp.l_s[:, k]) * S[:, k])  # type: ignore[arg-type]
            ds = ca.horzcat(*cols)  # type: ignore[assignment]
        for e in (0, 1):
            lo, hi = pb.comfort_bounds_at(e)
            y_lo = t_oc[:, e:h + e] - ds[:, e:h + e] - W / P1
            y = t_oc[:, e:h + e] - W / P1
            for j in range(n):
                idx = np.flatnonzero(rows_occ[j])
                if idx.size == 0:
                    continue
                scl = SCL[j, e * h:(e + 1) * h]
                sch = SCH[j, e * h:(e + 1) * h]
                g += [(y_lo[j, :] + scl)[idx.tolist()], (y[j, :] - sch)[idx.tolist()]]
                lbg += [lo[j, idx], np.full(idx.size, -np.inf)]
                ubg += [np.full(idx.size, np.inf), hi[j, idx]]
        g += [ca.vec(T + SL), ca.vec(T + D - SL), ca.vec(T - SL), ca.vec(T + D + SL)]
        big = np.full(n * h, np.inf)
        lbg += [np.full(n * h, pb.room_temp_min_c), -big, -big, np.full(n * h, pb.room_temp_min_c)]
        ubg += [big, np.full(n * h, pb.room_temp_max_c), np.full(n * h, pb.room_temp_max_c), big]
        zocc = pb.zone_occupied()
        for z, chans in enumerate(pb.zone_channels):
            if len(chans) > 1:
                zf = sum(V[c, :] for c in chans)
                g.append(zf.T)  # type: ignore[union-attr]
                lbg.append(pb.zone_min_flow_occupied_m3_s[z] * zocc[z])
                ubg.append(np.full(h, pb.zone_max_flow_m3_s[z]))
        vt = ca.sum1(V)                                                      # 1 x H
        gh = pb.ahu_rho_sigma / pb.eta_heating
        gc = pb.ahu_rho_sigma / pb.eta_cooling
        qhe = ca.DM(np.asarray(pb.room_params["q_he"], float))
        power = gh * vt * (u_k - TCU.T) + gc * vt * (t_mx - TCU.T) + pb.k_fan_kw_s2_m6 * vt ** 2 + ca.mtimes(qhe.T, S)
        obj = pb.dt_h * ca.sum2(power) + pb.penalty_comfort_kwh_per_k * (ca.sum1(ca.sum2(SCL)) + ca.sum1(ca.sum2(SCH))) \
            + pb.penalty_limits_kwh_per_k * ca.sum1(ca.sum2(SL))
        x = ca.vertcat(*[ca.vec(b) for b in self.blocks])
        gg = ca.vertcat(*[ca.vec(c) for c in g])
        self.lbg = np.concatenate([np.ravel(a) for a in lbg])
        self.ubg = np.concatenate([np.ravel(a) for a in ubg])
        # variable bounds (column-major vec of each block)
        c_lo, c_hi = pb.channel_bounds()
        s_ub, w_ub = pb.spot_bounds()
        u_lo = np.full(n_blocks, pb.supply_temp_min_c)
        u_hi = np.full(n_blocks, pb.supply_temp_max_c)
        if pb.u_hold_c is not None:
            u_lo[0] = u_hi[0] = pb.u_hold_c
        inf_nh = np.full((n, h), np.inf)
        lbx = [c_lo, u_lo, np.full(h, pb.recirc_min), np.full(h, -60.0), np.zeros((n, h)), np.zeros((n, h)),
               -inf_nh, -inf_nh, np.zeros((n, 2 * h)), np.zeros((n, 2 * h)), np.zeros((n, h))]
        ubx = [c_hi, u_hi, np.full(h, pb.recirc_max), np.full(h, 60.0), s_ub, w_ub, inf_nh, inf_nh,
               np.full((n, 2 * h), np.inf), np.full((n, 2 * h), np.inf), np.full((n, h), np.inf)]
        self.lbx = np.concatenate([np.ravel(a, order="F") for a in lbx])
        self.ubx = np.concatenate([np.ravel(a, order="F") for a in ubx])
        self.shapes = [(nc, h), (n_blocks,), (h,), (h,), (n, h), (n, h), (n, h), (n, h), (n, 2 * h), (n, 2 * h), (n, h)]
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-8, "ipopt.max_iter": 3000,
                "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes"}
        opts.update(ipopt_options or {})
        self.nlp = {"x": x, "f": obj, "g": gg}
        self.solver = ca.nlpsol("mpc_ipopt", "ipopt", self.nlp, opts)  # type: ignore[arg-type]

    def _unpack(self, xv: np.ndarray) -> list[np.ndarray]:
        out, i = [], 0
        for sh in self.shapes:
            size = int(np.prod(sh))
            out.append(np.reshape(xv[i:i + size], sh, order="F"))
            i += size
        return out

    def initial_guess(self, plan: Plan) -> np.ndarray:
        """A full start vector from a control plan: states simulated, T_cu and slacks consistent."""
        pb = self.pb
        ev = evaluate(pb, Plan(plan.flow_m3_s, plan.supply_temp_c, plan.heater_duty))
        nb = pb.new_block()
        nb[0] = True
        u_blocks = np.asarray(plan.supply_temp_c, float)[nb]
        t_ret = 0.5 * (ev.t_c[:, :-1] + ev.t_c[:, 1:]).mean(0)
        r = ev.recirc
        t_mx = r * t_ret + (1 - r) * np.asarray(pb.t_out_c, float)
        tcu = np.minimum(np.asarray(plan.supply_temp_c, float), t_mx)
        n, h = pb.n_rooms, pb.horizon
        t_oc = ev.t_c + ev.delta_k
        w = ev.fan_effect_pmv
        scl = np.zeros((n, 2 * h))
        sch = np.zeros((n, 2 * h))
        dsv = pb.heater_offset_k(np.asarray(plan.heater_duty, float)) if pb.occupant_heat_comfort == "robust" \
            else np.zeros((n, h + 1))
        for e in (0, 1):
            lo, hi = pb.comfort_bounds_at(e)
            y = t_oc[:, e:h + e] - w / P1
            scl[:, e * h:(e + 1) * h] = np.nan_to_num(np.maximum(lo - (y - dsv[:, e:h + e]), 0.0), posinf=0.0)
            sch[:, e * h:(e + 1) * h] = np.nan_to_num(np.maximum(y - hi, 0.0), posinf=0.0)
        sl = np.maximum.reduce([pb.room_temp_min_c - ev.t_c[:, 1:], ev.t_c[:, 1:] - pb.room_temp_max_c,
                                pb.room_temp_min_c - t_oc[:, 1:], t_oc[:, 1:] - pb.room_temp_max_c, np.zeros((n, h))])
        parts = [np.asarray(plan.flow_m3_s, float), u_blocks, r, tcu, np.asarray(plan.heater_duty, float), w,
                 ev.t_c[:, 1:], ev.delta_k[:, 1:], scl, sch, sl]
        x0 = np.concatenate([np.ravel(a, order="F") for a in parts])
        return np.clip(x0, self.lbx, self.ubx)

    def solve(self, start: Plan, label: str = "start") -> IpoptResult:
        t0 = time.perf_counter()
        x0 = self.initial_guess(start)
        sol = self.solver(x0=x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        wall = time.perf_counter() - t0
        stats = self.solver.stats()
        xv = np.asarray(sol["x"]).ravel()
        V, U, R, _, S, W, *_ = self._unpack(xv)
        u = U[self.block_of]
        plan = Plan(V, u, S, recirc=R, fan_effect_pmv=None)
        ev = evaluate(self.pb, Plan(V, u, S))           # best r and w for the same controls (same evaluator)
        return IpoptResult(plan=plan, evaluation=ev, ipopt_objective=float(sol["f"]),
                           status=str(stats.get("return_status")), success=bool(stats.get("success")), wall_s=wall,
                           iterations=int(stats.get("iter_count", -1)), start=label)


def standard_starts(pb: MpcProblem, warm: Plan | None = None) -> dict[str, Plan]:
    """The IPOPT starting points of the comparison protocol (docs/mpc.md): cold (zone minimum flow,
    u = 22 degC), the recorded warm start (previous plan shifted) if any, and four constant plans."""
    n, h = pb.n_rooms, pb.horizon
    c_lo, c_hi = pb.channel_bounds()
    zero_s = np.zeros((n, h))

    def const(v: float, u: float) -> Plan:
        uu = np.full(h, u if pb.u_hold_c is None else pb.u_hold_c)
        uu[1:] = u
        nb = pb.new_block()
        for k in range(1, h):
            if not nb[k]:
                uu[k] = uu[k - 1]
        return Plan(np.clip(np.full_like(c_lo, v), c_lo, c_hi), uu, zero_s)
    warm_u = 20.0 if pb.season == "summer" else 26.0
    starts = {"cold": const(0.0, 22.0)}
    if warm is not None:
        starts["warm-shifted"] = warm
    starts.update({"v0.3-u" + str(int(warm_u)): const(0.3, warm_u), "v1.0-u" + str(int(warm_u)): const(1.0, warm_u),
                   "v0.5-u16": const(0.5, 16.0), "v0.5-u30": const(0.5, 30.0)})
    return starts


def best_of_starts(pb: MpcProblem, warm: Plan | None = None, ipopt_options: dict | None = None) -> list[IpoptResult]:
    """IPOPT from every standard start, sorted by the true-model objective (best first)."""
    ref = IpoptReference(pb, ipopt_options)
    res = [ref.solve(p, k) for k, p in standard_starts(pb, warm).items()]
    return sorted(res, key=lambda r: r.evaluation.objective)
