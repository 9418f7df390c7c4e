"""The same MPC problem in do-mpc (CasADi + IPOPT), for the benchmark only (benchmarks/bench_mpc.py).

do-mpc is an optional dependency (``pip install "do-mpc>=4.6,<6"``); it is imported lazily.

Model (``do_mpc.model.Model("discrete")``, t_step = 600 s, n_horizon = H):

* states  T (n), Delta (n), U_prev (1: the supply temperature of the previous step);
* inputs  V (channels), dU (1), r (1), T_cu (1), S (n), w (n);
* time-varying parameters: T_ex, occupancy (n), nb (1 where u may change at this step),
  flow minimum per channel, SPOT bounds (n, n), comfort bounds at both grid points (4 n).

u_k = U_prev + nb_k dU_k (so u is constant within the clock hour, and the held first step of a
non-hourly decision keeps U_prev = u_hold), x+ = the exact 20-substep composed map (as in
``reference.py``, written out as the plant's forward-Euler steps). The stage cost is Eq. 2/8 with
T_ret the trapezoid (T_k + T_k+1)/2, soft constraints (do-mpc's ``set_nl_cons(soft_constraint=True)``,
a linear penalty on one slack per constraint and step) carry the comfort band at both grid points
(M_c) and the room limits at p = k + 1 (M_l), exactly the L1 penalties of ``problem.evaluate``.
Only instances with ``occupant_heat_comfort == "nominal"`` are supported (the recorded ones).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from thermalsim.control.mpc.problem import MpcProblem, Plan, evaluate
from thermalsim.physics.comfort import P1

BIG_K = 1.0e3   # comfort bound where unoccupied (never active)


@dataclass
class DoMpcResult:
    plan: Plan
    objective: float          # true-model objective of the plan (problem.evaluate)
    wall_s: float             # make_step wall time
    success: bool
    iterations: int


class DoMpcReference:
    """One do-mpc MPC object for a problem structure (rooms, channels, horizon); ``solve`` per instance."""

    def __init__(self, structure: MpcProblem, ipopt_options: dict | None = None):
        import casadi as ca
        import do_mpc

        pb = structure
        self.n, self.h, self.nc = pb.n_rooms, pb.horizon, pb.n_channels
        n, nc = self.n, self.nc
        self.rc = pb.room_channel()
        self.share = pb.room_share()
        model = do_mpc.model.Model("discrete")
        T = model.set_variable("_x", "T", shape=(n, 1))
        D = model.set_variable("_x", "D", shape=(n, 1))
        Up = model.set_variable("_x", "Up", shape=(1, 1))
        V = model.set_variable("_u", "V", shape=(nc, 1))
        dU = model.set_variable("_u", "dU", shape=(1, 1))
        R = model.set_variable("_u", "r", shape=(1, 1))
        TCU = model.set_variable("_u", "tcu", shape=(1, 1))
        S = model.set_variable("_u", "S", shape=(n, 1))
        W = model.set_variable("_u", "w", shape=(n, 1))
        tex = model.set_variable("_tvp", "tex")
        occ = model.set_variable("_tvp", "occ", shape=(n, 1))
        nb = model.set_variable("_tvp", "nb")
        vmin = model.set_variable("_tvp", "vmin", shape=(nc, 1))
        sub = model.set_variable("_tvp", "sub", shape=(n, 1))
        wub = model.set_variable("_tvp", "wub", shape=(n, 1))
        lo0 = model.set_variable("_tvp", "lo0", shape=(n, 1))
        hi0 = model.set_variable("_tvp", "hi0", shape=(n, 1))
        lo1 = model.set_variable("_tvp", "lo1", shape=(n, 1))
        hi1 = model.set_variable("_tvp", "hi1", shape=(n, 1))
        rp = {k: np.asarray(v, float) for k, v in pb.room_params.items()}

        def dyn(T, D, Up, V, dU, S, tex, occ, nb):
            u = Up + nb * dU
            tau = pb.tau_s
            t_next, d_next = [], []
            for j in range(n):
                v = V[int(self.rc[j])] * float(self.share[j])
                tn, dn = T[j], D[j]
                c, rs = float(rp["c_room"][j]), float(rp["rho_sigma"][j])
                for _ in range(pb.n_sub):     # literally the plant's forward-Euler steps
                    if pb.single_region:
                        tn = tn + tau / c * (rs * v * (u - tn) + rp["alpha_ex"][j] * (tex - tn)
                                             + (rp["q_ap"][j] + rp["q_oc"][j]) * occ[j])
                    else:
                        coupling = rp["alpha_in"][j] * dn
                        tn1 = tn + tau / c * (rs * v * (u - tn) + rp["alpha_ex"][j] * (tex - tn)
                                              + rp["q_ap"][j] * occ[j] + coupling)
                        dn = dn + tau / rp["c_oc"][j] * (rp["q_oc"][j] * occ[j] + rp["q_he"][j] * S[j] - coupling)
                        tn = tn1
                t_next.append(tn)
                d_next.append(0 * dn if pb.single_region else dn)
            return u, ca.vertcat(*t_next), ca.vertcat(*d_next)

        u, Tn, Dn = dyn(T, D, Up, V, dU, S, tex, occ, nb)
        model.set_rhs("T", Tn)
        model.set_rhs("D", Dn)
        model.set_rhs("Up", u)
        t_ret = ca.sum1(T + Tn) * (0.5 / n)
        t_mx = R * t_ret + (1 - R) * tex
        vt = ca.sum1(V)
        gh = pb.ahu_rho_sigma / pb.eta_heating
        gc = pb.ahu_rho_sigma / pb.eta_cooling
        qhe = ca.DM(rp["q_he"])
        power = gh * vt * (u - TCU) + gc * vt * (t_mx - TCU) + pb.k_fan_kw_s2_m6 * vt ** 2 + ca.mtimes(qhe.T, S)
        model.set_expression("power", power)
        model.setup()
        self.model = model
        # expressions of the MPC (constraints) must use the set-up model's symbols
        x_, u_, p_ = model.x, model.u, model.tvp
        T, D, Up = x_["T"], x_["D"], x_["Up"]
        V, dU, R, TCU, S, W = u_["V"], u_["dU"], u_["r"], u_["tcu"], u_["S"], u_["w"]
        tex, occ, nb, vmin, sub, wub = p_["tex"], p_["occ"], p_["nb"], p_["vmin"], p_["sub"], p_["wub"]
        lo0, hi0, lo1, hi1 = p_["lo0"], p_["hi0"], p_["lo1"], p_["hi1"]
        u, Tn, Dn = dyn(T, D, Up, V, dU, S, tex, occ, nb)
        t_mx = R * (ca.sum1(T + Tn) * (0.5 / n)) + (1 - R) * tex
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = self.h
        mpc.settings.t_step = pb.n_sub * pb.tau_s
        mpc.settings.n_robust = 0
        mpc.settings.store_full_solution = False
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.tol": 1e-8,
                "ipopt.max_iter": 3000, "ipopt.mu_strategy": "adaptive"}
        opts.update(ipopt_options or {})
        mpc.settings.nlpsol_opts = opts
        mpc.set_objective(lterm=pb.dt_h * model.aux["power"], mterm=0 * T[0])
        mpc.bounds["lower", "_u", "V"] = 0.0
        mpc.bounds["upper", "_u", "V"] = float(max(pb.zone_max_flow_m3_s))
        mpc.bounds["lower", "_u", "r"] = pb.recirc_min
        mpc.bounds["upper", "_u", "r"] = pb.recirc_max
        mpc.bounds["lower", "_u", "S"] = 0.0
        mpc.bounds["lower", "_u", "w"] = 0.0
        mpc.bounds["lower", "_u", "tcu"] = -60.0
        mpc.bounds["upper", "_u", "tcu"] = 60.0
        mpc.bounds["lower", "_u", "dU"] = -(pb.supply_temp_max_c - pb.supply_temp_min_c)
        mpc.bounds["upper", "_u", "dU"] = pb.supply_temp_max_c - pb.supply_temp_min_c
        mc, ml = pb.penalty_comfort_kwh_per_k, pb.penalty_limits_kwh_per_k
        mpc.set_nl_cons("u_lo", pb.supply_temp_min_c - u, ub=0.0)
        mpc.set_nl_cons("u_hi", u - pb.supply_temp_max_c, ub=0.0)
        mpc.set_nl_cons("hold_a", (1 - nb) * dU, ub=0.0)
        mpc.set_nl_cons("hold_b", -(1 - nb) * dU, ub=0.0)
        mpc.set_nl_cons("tcu_u", TCU - u, ub=0.0)
        mpc.set_nl_cons("tcu_mx", TCU - t_mx, ub=0.0)
        mpc.set_nl_cons("vmin", vmin - V, ub=0.0)
        mpc.set_nl_cons("s_ub", S - sub, ub=0.0)
        mpc.set_nl_cons("w_ub", W - wub, ub=0.0)
        y0 = T + D - W / P1
        y1 = Tn + Dn - W / P1
        mpc.set_nl_cons("comf_lo0", lo0 - y0, ub=0.0, soft_constraint=True, penalty_term_cons=mc)
        mpc.set_nl_cons("comf_hi0", y0 - hi0, ub=0.0, soft_constraint=True, penalty_term_cons=mc)
        mpc.set_nl_cons("comf_lo1", lo1 - y1, ub=0.0, soft_constraint=True, penalty_term_cons=mc)
        mpc.set_nl_cons("comf_hi1", y1 - hi1, ub=0.0, soft_constraint=True, penalty_term_cons=mc)
        tmin, tmax = pb.room_temp_min_c, pb.room_temp_max_c
        mpc.set_nl_cons("lim_t_lo", tmin - Tn, ub=0.0, soft_constraint=True, penalty_term_cons=ml)
        mpc.set_nl_cons("lim_t_hi", Tn - tmax, ub=0.0, soft_constraint=True, penalty_term_cons=ml)
        mpc.set_nl_cons("lim_o_lo", tmin - (Tn + Dn), ub=0.0, soft_constraint=True, penalty_term_cons=ml)
        mpc.set_nl_cons("lim_o_hi", (Tn + Dn) - tmax, ub=0.0, soft_constraint=True, penalty_term_cons=ml)
        self._tvp = mpc.get_tvp_template()
        mpc.set_tvp_fun(lambda t_now: self._tvp)
        t0 = time.perf_counter()
        mpc.setup()
        self.setup_s = time.perf_counter() - t0
        self.mpc = mpc

    def _set_data(self, pb: MpcProblem) -> None:
        if pb.occupant_heat_comfort != "nominal":
            raise ValueError("the do-mpc reference supports occupant_heat_comfort = 'nominal' only")
        h = self.h
        occ = pb.occ()
        nb = pb.new_block().astype(float)
        c_lo, _ = pb.channel_bounds()
        s_ub, w_ub = pb.spot_bounds()
        (lo0, hi0), (lo1, hi1) = pb.comfort_bounds_at(0), pb.comfort_bounds_at(1)
        fix = lambda a, s: np.where(np.isfinite(a), a, s * BIG_K)  # noqa: E731
        tv = self._tvp
        tex = np.asarray(pb.t_out_c, float)
        for k in range(h + 1):
            kk = min(k, h - 1)
            tv["_tvp", k, "tex"] = tex[kk]
            tv["_tvp", k, "occ"] = occ[:, kk]
            tv["_tvp", k, "nb"] = nb[kk] if k < h else 1.0
            tv["_tvp", k, "vmin"] = c_lo[:, kk]
            tv["_tvp", k, "sub"] = s_ub[:, kk]
            tv["_tvp", k, "wub"] = w_ub[:, kk]
            tv["_tvp", k, "lo0"] = fix(lo0[:, kk], -1)
            tv["_tvp", k, "hi0"] = fix(hi0[:, kk], 1)
            tv["_tvp", k, "lo1"] = fix(lo1[:, kk], -1)
            tv["_tvp", k, "hi1"] = fix(hi1[:, kk], 1)

    def _x0(self, pb: MpcProblem, u_first: float) -> np.ndarray:
        d0 = np.zeros(self.n) if pb.single_region else np.asarray(pb.delta0_k, float)
        up = pb.u_hold_c if pb.u_hold_c is not None else u_first
        return np.concatenate([np.asarray(pb.t0_c, float), d0, [up]]).reshape(-1, 1)

    def solve(self, pb: MpcProblem, start: Plan) -> DoMpcResult:
        """One MPC step from the initial guess ``start`` (states simulated from it)."""
        mpc, h, n = self.mpc, self.h, self.n
        self._set_data(pb)
        ev = evaluate(pb, Plan(start.flow_m3_s, start.supply_temp_c, start.heater_duty))
        u = np.asarray(start.supply_temp_c, float)
        x0 = self._x0(pb, float(u[0]))
        mpc.x0 = x0
        ox = mpc.opt_x_num
        up = float(x0[-1, 0])
        for k in range(h + 1):
            ox["_x", k, 0, -1] = np.concatenate([ev.t_c[:, k], ev.delta_k[:, k], [up]])
            if k < h:
                uk = u[k]
                t_ret = 0.5 * (ev.t_c[:, k] + ev.t_c[:, k + 1]).mean()
                tmx = ev.recirc[k] * t_ret + (1 - ev.recirc[k]) * pb.t_out_c[k]
                ox["_u", k, 0] = np.concatenate([np.asarray(start.flow_m3_s, float)[:, k], [uk - up], [ev.recirc[k]],
                                                 [min(uk, tmx)], np.asarray(start.heater_duty, float)[:, k],
                                                 ev.fan_effect_pmv[:, k]])
                up = uk
        mpc.flags["set_initial_guess"] = True
        t0 = time.perf_counter()
        mpc.make_step(x0)
        wall = time.perf_counter() - t0
        stats = mpc.solver_stats
        ox = mpc.opt_x_num
        V = np.zeros((self.nc, h))
        uu = np.zeros(h)
        S = np.zeros((n, h))
        for k in range(h):
            uk = np.asarray(ox["_u", k, 0]).ravel()
            xk = np.asarray(ox["_x", k, 0, -1]).ravel()
            V[:, k] = uk[:self.nc]
            nbk = float(self._tvp["_tvp", k, "nb"])
            uu[k] = xk[-1] + nbk * uk[self.nc]
            S[:, k] = uk[self.nc + 3:self.nc + 3 + n]
        V = np.maximum(V, 0.0)
        plan = Plan(V, uu, np.clip(S, 0.0, None))
        obj = evaluate(pb, plan).objective
        return DoMpcResult(plan=plan, objective=obj, wall_s=wall, success=bool(stats.get("success", False)),
                           iterations=int(stats.get("iter_count", -1)))
