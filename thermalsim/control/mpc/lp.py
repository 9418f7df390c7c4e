"""The SCP subproblem as one LP, assembled directly in numpy for ``highspy`` (docs/mpc.md §3).

The declared model is the Pyomo model of ``pyomo_model.py``; this module builds the *same* LP
(same rows, columns, coefficients, bounds and costs; ``tests/mpc/test_lp.py`` proves it) without
Pyomo's per-coefficient Python work: the sparsity pattern is fixed per problem structure and
computed once, every number of one subproblem is a numpy expression, and the LP reaches HiGHS in
one ``passModel`` call.

Formulation (one subproblem, linearised at the iterate with flows V̄; docs/mpc.md §1-2):

* states T_jp (p = 0..H, T_j0 fixed) and, only when the SPOT heater is available, its part of the
  occupied-region offset H_jp (H_j0 = 0). Delta = Delta^0 + H, where Delta^0 (the offset without
  any heater: measured Delta_0 and the predicted occupant heat) does not depend on any decision
  (``MpcProblem.delta_free_k``), so it is data, not a variable;
* dynamics  T_{k+1} - phi T_k - psi H_k - g_u u_k - g_s S_k - g_v V_k = c - g_v V̄ + psi Delta^0_k,
            H_{k+1} - b^N H_k - l_s S_k = 0;
* two timescales (hold rows on u), mixed air m in its segment (two rows with the iterate's sign),
  coil rows q_h, q_c >= rho sigma (V̄ u - V̄ m + (ū - m̄)(V - V̄))/eta, fan power as the maximum of
  tangents, zone flow rows for zones with several channels;
* comfort, Eq. 11, with L1 slack. Without the fan (NS, or SA in winter) the rows of interval k at
  grid point k+1 and of interval k+1 at the same grid point are one row per grid point, whose slack
  costs M_c times the number of predicted-occupied intervals it bounds (1 or 2): the objective is
  that of the per-interval rows, with half the rows. With the fan (w_jk per interval) the rows
  stay per interval and grid point;
* room limits 18..28 degC on T and T_oc = T + Delta with one slack per (room, grid point), as two
  rows: T + s >= T_min + max(0, -Delta^0) and T + H - s <= T_max - max(0, Delta^0). Exact (the
  same as the four rows T, T_oc >= T_min, T, T_oc <= T_max) when Delta^0 >= 0, which holds for
  the plant (Delta starts at 0 and receives only heat); for a negative Delta^0 it is a restriction,
  never a relaxation.

Unoccupied comfort rows are free rows (bounds -inf..inf), so the structure, and with it the
HiGHS basis, is the same at every decision of a run.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thermalsim.control.mpc.problem import MpcProblem
from thermalsim.physics.comfort import P1

#: Fixed tangent points of the fan-power outer approximation [m^3/s]; one more moves with the iterate.
FAN_TANGENTS_M3_S: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 3.0)
INF = np.inf


@dataclass(frozen=True)
class LpNumbers:
    """Every number of one subproblem (the values of the Pyomo model's mutable parameters).

    Shapes: (n, H) per room and interval, (n, H+1) per grid point, (H,) per interval, (nc, H) per
    channel. Units: K, degC, m^3/s, kW, kWh/K (penalties)."""

    phi: np.ndarray
    psi: np.ndarray
    g_u: np.ndarray
    g_s: np.ndarray
    g_v: np.ndarray              # dT_{k+1}/dV_channel at the iterate [K per m^3/s]
    rhs_dyn: np.ndarray          # c - g_v V̄ + psi Delta^0_k
    b_n: np.ndarray
    l_s: np.ndarray
    t0_c: np.ndarray             # (n,)
    v_lo: np.ndarray
    v_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    m_lo: np.ndarray
    m_hi: np.ndarray
    hold_lo: np.ndarray          # (H-1,)
    hold_hi: np.ndarray
    sig: np.ndarray              # sign of T_ret - T_ex at the iterate
    t_out_c: np.ndarray
    r_min: float
    r_max: float
    v_bar_total: np.ndarray      # V̄ per interval [m^3/s]
    du_bar: np.ndarray           # ū - m̄ [K]
    g_heat: float                # rho sigma / eta_h [kJ/(m^3 K)]
    g_cool: float
    k_fan: float
    v_tangent: np.ndarray        # (H, NT)
    zone_lo: np.ndarray          # (n_multi_zones, H)
    zone_hi: np.ndarray
    heater_ub: np.ndarray
    fan_ub: np.ndarray
    comfort_lo: np.ndarray       # rhs of the comfort rows (Delta^0 moved in); merged (n, H+1) or (n, H, 2)
    comfort_hi: np.ndarray
    comfort_slack_ub: tuple[np.ndarray, np.ndarray]    # (lower, upper) rows' comfort slack bounds
    comfort_slack_cost: tuple[np.ndarray, np.ndarray]  # [kWh/K]
    limit_lo: np.ndarray         # separate limit rows: (n, H) rhs, grid points 1..H; merged: unused
    limit_hi: np.ndarray
    dt_h: float
    q_he_kw: np.ndarray          # (n,)
    penalty_comfort: float
    penalty_limits: float
    limit_slack_ub: tuple[np.ndarray, np.ndarray] | None = None     # merged limits: (n, H+1) limit-slack bounds
    limit_slack_cost: tuple[np.ndarray, np.ndarray] | None = None
    # move-blocking rows (layout.move_blocking): V_k - V_{k-1} and S_k - S_{k-1} in [lo, hi] for k = 1..H-1,
    # [0, 0] where step k continues a block, free where it starts one; (nc, H-1) and (n, H-1)
    vhold_lo: np.ndarray | None = None
    vhold_hi: np.ndarray | None = None
    shold_lo: np.ndarray | None = None
    shold_hi: np.ndarray | None = None


@dataclass
class HighsLpArrays:
    """One LP in the arrays ``highspy.Highs.passModel`` takes (column-wise matrix)."""

    offset: float
    col_cost: np.ndarray
    col_lower: np.ndarray
    col_upper: np.ndarray
    row_lower: np.ndarray
    row_upper: np.ndarray
    a_start: np.ndarray
    a_index: np.ndarray
    a_value: np.ndarray


@dataclass
class _Block:
    """Indices of one block of columns or rows (an index array of the block's natural shape)."""

    name: str
    index: np.ndarray


@dataclass
class LpLayout:
    """Columns, rows and the fixed sparsity pattern of the LP of one problem structure.

    Structure = rooms, horizon, channels, zones, which SPOT devices exist and the comfort mode;
    everything else (every coefficient and bound) changes per subproblem."""

    n: int
    h: int
    channel_rooms: list[list[int]]
    zone_channels: list[list[int]]
    heater: bool
    fan: bool
    robust: bool
    fan_tangent_rows: bool = False             # fan power k_f V^2 as rows of tangents (else linearised in the cost)
    move_blocking: bool = False                # hold rows on the flows (and heater duty) per block, docs/mpc.md §3
    n_cols: int = 0
    n_rows: int = 0
    cols: dict[str, np.ndarray] = field(default_factory=dict)
    rows: dict[str, np.ndarray] = field(default_factory=dict)
    entry_groups: list[tuple[str, np.ndarray, np.ndarray]] = field(default_factory=list)
    csc_order: np.ndarray | None = None
    a_start: np.ndarray | None = None
    a_index: np.ndarray | None = None
    col_shift: np.ndarray | None = None       # new column i takes the old value at col_shift[i]
    row_shift: np.ndarray | None = None
    entry_col: np.ndarray | None = None       # column of every matrix entry (column-wise order)
    col_time: np.ndarray | None = None        # time index (step or grid point) of every column, for basis repair
    row_time: np.ndarray | None = None
    droppable_rows: np.ndarray | None = None  # comfort and room-limit rows (bool, n_rows): rows by need
    slack_cols: np.ndarray | None = None      # slack columns of those rows (bool, n_cols)
    _restrict_memo: tuple | None = None       # the last restriction's pattern (rows by need repeat)
    _droppable_entries: tuple | None = None   # (entry positions, rows, columns) of the droppable rows' entries

    @classmethod
    def for_problem(cls, pb: MpcProblem, *, fan_tangent_rows: bool = False, move_blocking: bool = False) -> "LpLayout":
        heater = bool(pb.heater_available and not pb.single_region)
        lay = cls(n=pb.n_rooms, h=pb.horizon, channel_rooms=[list(c) for c in pb.channel_rooms],
                  zone_channels=[list(z) for z in pb.zone_channels], heater=heater,
                  fan=bool(pb.fan_available), robust=pb.occupant_heat_comfort == "robust",
                  fan_tangent_rows=fan_tangent_rows, move_blocking=move_blocking)
        lay._build(pb.room_channel())
        return lay

    def matches(self, pb: MpcProblem) -> bool:
        heater = bool(pb.heater_available and not pb.single_region)
        return (pb.n_rooms == self.n and pb.horizon == self.h and heater == self.heater
                and bool(pb.fan_available) == self.fan and (pb.occupant_heat_comfort == "robust") == self.robust
                and [list(c) for c in pb.channel_rooms] == self.channel_rooms
                and [list(z) for z in pb.zone_channels] == self.zone_channels)

    @property
    def merged_comfort(self) -> bool:
        """One comfort row per grid point (no fan: the two intervals of a grid point share a row)."""
        return not self.fan

    @property
    def merged_limits(self) -> bool:
        """Room limits inside the merged comfort rows (one row per grid point and side with a comfort
        slack and a limit slack). Needs the same left-hand side: not with the heater in "nominal"
        comfort mode, whose lower comfort row has H and the lower limit row has not."""
        return self.merged_comfort and not (self.heater and not self.robust)

    @property
    def multi_zones(self) -> list[int]:
        return [z for z, ch in enumerate(self.zone_channels) if len(ch) > 1]

    # ------------------------------------------------------------------ construction
    def _build(self, room_channel: np.ndarray) -> None:
        n, h, nc = self.n, self.h, len(self.channel_rooms)
        nt = len(FAN_TANGENTS_M3_S) + 1
        comfort_shape = (n, h + 1) if self.merged_comfort else (n, h, 2)
        col_blocks: list[tuple[str, tuple[int, ...]]] = [("T", (n, h + 1))]
        if self.heater:
            col_blocks.append(("H", (n, h + 1)))
        col_blocks += [("V", (nc, h)), ("u", (h,)), ("m", (h,)), ("qh", (h,)), ("qc", (h,))]
        if self.fan_tangent_rows:
            col_blocks.append(("pf", (h,)))
        if self.heater:
            col_blocks.append(("S", (n, h)))
        if self.fan:
            col_blocks.append(("w", (n, h)))
        col_blocks += [("scl", comfort_shape), ("sch", comfort_shape)]
        col_blocks += [("sll", (n, h + 1)), ("slh", (n, h + 1))] if self.merged_limits else [("sl", (n, h))]
        row_blocks: list[tuple[str, tuple[int, ...]]] = [("dynT", (n, h))]
        if self.heater:
            row_blocks.append(("dynH", (n, h)))
        row_blocks.append(("hold", (h - 1,)))
        if self.move_blocking:
            row_blocks.append(("vhold", (nc, h - 1)))
            if self.heater:
                row_blocks.append(("shold", (n, h - 1)))
        row_blocks += [("mixA", (h,)), ("mixB", (h,)), ("heat", (h,)), ("cool", (h,)),
                       ("fan", (h, nt if self.fan_tangent_rows else 0)), ("zone", (len(self.multi_zones), h)),
                       ("cLo", comfort_shape), ("cHi", comfort_shape)]
        if not self.merged_limits:
            row_blocks += [("lLo", (n, h)), ("lHi", (n, h))]
        self.n_cols = self._allocate(col_blocks, self.cols)
        self.n_rows = self._allocate(row_blocks, self.rows)
        self.col_shift = self._shift_map(self.cols, self.n_cols)
        self.row_shift = self._shift_map(self.rows, self.n_rows)
        self.col_time = self._time_index(self.cols, self.n_cols)
        self.row_time = self._time_index(self.rows, self.n_rows)
        self.entry_groups = self._pattern(room_channel)
        rows = np.concatenate([r for _, r, _ in self.entry_groups])
        cols = np.concatenate([c for _, _, c in self.entry_groups])
        order = np.lexsort((rows, cols))               # column-major, rows ascending within a column
        self.csc_order = order
        self.a_index = rows[order].astype(np.int32)
        counts = np.bincount(cols, minlength=self.n_cols)
        self.a_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.entry_col = np.repeat(np.arange(self.n_cols), counts)
        self.droppable_rows = np.zeros(self.n_rows, dtype=bool)
        for name in ("cLo", "cHi", "lLo", "lHi"):
            if name in self.rows:
                self.droppable_rows[self.rows[name].ravel()] = True
        self.slack_cols = np.zeros(self.n_cols, dtype=bool)
        for name in ("scl", "sch", "sll", "slh", "sl"):
            if name in self.cols:
                self.slack_cols[self.cols[name].ravel()] = True
        pairs = cols.astype(np.int64) * self.n_rows + rows
        if np.unique(pairs).size != pairs.size:      # pragma: no cover - a layout bug, not an input error
            raise RuntimeError("duplicate (row, column) entries in the LP pattern")

    @staticmethod
    def _shift_map(blocks: dict[str, np.ndarray], size: int) -> np.ndarray:
        """Index map of a one-step shift in time (the last step repeated), as ``shift_plan`` shifts a plan.

        Per-interval blocks of one dimension (u, m, coil and fan rows ...) have time on axis 0,
        every other block on axis 1 (rooms or channels first)."""
        out = np.arange(size, dtype=np.int64)
        for name, idx in blocks.items():
            if idx.size == 0:
                continue
            axis = 0 if (idx.ndim == 1 or name == "fan") else 1
            n_t = idx.shape[axis]
            out[idx] = np.take(idx, np.minimum(np.arange(n_t) + 1, n_t - 1), axis=axis)
        return out

    @staticmethod
    def _time_index(blocks: dict[str, np.ndarray], size: int) -> np.ndarray:
        """Time index (interval or grid point) of every column or row, on the axes of ``_shift_map``."""
        out = np.zeros(size, dtype=np.int64)
        for name, idx in blocks.items():
            if idx.size == 0:
                continue
            axis = 0 if (idx.ndim == 1 or name == "fan") else 1
            shape = [1] * idx.ndim
            shape[axis] = idx.shape[axis]
            out[idx] = np.broadcast_to(np.arange(idx.shape[axis]).reshape(shape), idx.shape)
        return out

    def repair_basis(self, lp: "HighsLpArrays", col_status: np.ndarray,
                     row_status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A start basis (HiGHS status codes of ``lp``'s columns and rows, e.g. a shifted one) made
        structurally sound for ``lp``: exactly one basic variable per row and none of the simplest
        singularities, so that HiGHS need not complete or repair it (docs/mpc.md §3, warm starts).

        A shifted basis is the previous LP's basis moved one step in time. Three things about it are
        wrong by construction: a column that is fixed now (the held supply temperature u_0, the
        initial states) may carry a basic status; a row at the first grid point whose only structural
        entries are now fixed columns is an empty row of the basis matrix if it is nonbasic; and the
        step dropped at the start and the step repeated at the end need not have had the same number
        of basic variables. HiGHS completes such a basis by its own choice of slacks, and on a winter
        SA day that choice gave near-singular bases (dual values ~1e19, "solve error") on 5 of 144
        first trust-region LPs. Repair, in this order: fixed columns nonbasic; a basic column whose
        every entry lies in rows with basic slacks (it is in their span) nonbasic; a nonbasic row with
        no basic column entry basic; then the count: missing basic variables are the slacks of the
        latest nonbasic inequality rows, surplus ones the latest basic columns with a finite bound,
        made nonbasic at their nearer bound (the end of the horizon, where the shift repeated a step,
        is where the count is off)."""
        assert self.col_time is not None and self.row_time is not None     # built with the layout
        col = np.asarray(col_status, dtype=np.int64).copy()
        row = np.asarray(row_status, dtype=np.int64).copy()
        lo, hi = lp.col_lower, lp.col_upper
        fixed = lo == hi
        col[fixed & (col == 1)] = 0
        entry_col = self._entry_col(lp)
        nz = lp.a_value != 0.0                                   # HiGHS drops the zero entries
        for _ in range(2):
            basic_row = row == 1
            in_nonbasic_row = np.bincount(entry_col[nz], weights=~basic_row[lp.a_index[nz]], minlength=self.n_cols)
            spanned = (col == 1) & (in_nonbasic_row == 0)
            col[spanned] = np.where(np.isfinite(lo[spanned]), 0, np.where(np.isfinite(hi[spanned]), 2, 3))
            basic_in_row = np.bincount(lp.a_index[nz], weights=(col == 1)[entry_col[nz]], minlength=self.n_rows)
            row[(row != 1) & (basic_in_row == 0)] = 1
        deficit = self.n_rows - int(np.count_nonzero(col == 1) + np.count_nonzero(row == 1))
        if deficit > 0:
            cand = np.flatnonzero((row != 1) & (lp.row_lower < lp.row_upper))
            pick = cand[np.argsort(-self.row_time[cand], kind="stable")[:deficit]]
            row[pick] = 1
        elif deficit < 0:
            cand = np.flatnonzero((col == 1) & (np.isfinite(lo) | np.isfinite(hi)))
            pick = cand[np.argsort(-self.col_time[cand], kind="stable")[:-deficit]]
            col[pick] = _nearer_bound_status(lo[pick], hi[pick])
        return col, row

    def shift_point(self, col_value: np.ndarray, row_value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """An LP point (column values, row activities) moved one step forward in time."""
        return col_value[self.col_shift], row_value[self.row_shift]

    def shift_basis(self, col_status: np.ndarray, row_status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A basis (HiGHS status codes) moved one step forward in time, as the next decision's start.

        The states' first grid point is fixed (the measured initial state; the heater part 0), so
        its column is made nonbasic: shifted, it would carry the status of the old second grid
        point (basic), one basic variable per room and state block more than the dynamics rows
        need, and HiGHS would start from a nearly singular basis (measured on a winter SA day: the
        dual simplex failed on 62 of 144 first LPs with it, on 19 without)."""
        col, row = self.shift_point(col_status, row_status)
        col = col.copy()
        for name in ("T", "H"):
            if name in self.cols:
                col[self.cols[name][:, 0]] = 0
        return col, row

    @staticmethod
    def _allocate(blocks: list[tuple[str, tuple[int, ...]]], out: dict[str, np.ndarray]) -> int:
        start = 0
        for name, shape in blocks:
            size = int(np.prod(shape)) if shape else 1
            out[name] = np.arange(start, start + size, dtype=np.int64).reshape(shape)
            start += size
        return start

    def _pattern(self, room_channel: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(group name, rows, cols) of every structural matrix entry, in a fixed order."""
        n, h = self.n, self.h
        c, r = self.cols, self.rows
        nc = len(self.channel_rooms)
        nt = len(FAN_TANGENTS_M3_S) + 1
        rc = np.asarray(room_channel)
        g: list[tuple[str, np.ndarray, np.ndarray]] = []

        def add(name: str, rows: np.ndarray, cols: np.ndarray | None) -> None:
            rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
            g.append((name, rows.ravel().astype(np.int64), cols.ravel().astype(np.int64)))

        add("dynT.T1", r["dynT"], c["T"][:, 1:])
        add("dynT.T0", r["dynT"], c["T"][:, :-1])
        add("dynT.u", r["dynT"], c["u"][None, :])
        add("dynT.V", r["dynT"], c["V"][rc, :])
        if self.heater:
            add("dynT.H", r["dynT"], c["H"][:, :-1])
            add("dynT.S", r["dynT"], c["S"])
            add("dynH.H1", r["dynH"], c["H"][:, 1:])
            add("dynH.H0", r["dynH"], c["H"][:, :-1])
            add("dynH.S", r["dynH"], c["S"])
        add("hold.u1", r["hold"], c["u"][1:])
        add("hold.u0", r["hold"], c["u"][:-1])
        if self.move_blocking:
            add("vhold.V1", r["vhold"], c["V"][:, 1:])
            add("vhold.V0", r["vhold"], c["V"][:, :-1])
            if self.heater:
                add("shold.S1", r["shold"], c["S"][:, 1:])
                add("shold.S0", r["shold"], c["S"][:, :-1])
        add("mixA.m", r["mixA"], c["m"])
        add("mixB.m", r["mixB"], c["m"])
        t_pair = np.concatenate([c["T"][:, :-1], c["T"][:, 1:]], axis=0).T     # (h, 2n): T_jk and T_j,k+1
        add("mixA.T", r["mixA"][:, None], t_pair)
        add("mixB.T", r["mixB"][:, None], t_pair)
        for row, q in (("heat", "qh"), ("cool", "qc")):
            add(f"{row}.q", r[row], c[q])
            add(f"{row}.u", r[row], c["u"])
            add(f"{row}.m", r[row], c["m"])
            add(f"{row}.V", r[row][None, :], c["V"])                           # every channel of interval k
        if self.fan_tangent_rows:
            add("fan.p", r["fan"], c["pf"][:, None])
            add("fan.V", np.broadcast_to(r["fan"][None, :, :], (nc, h, nt)), c["V"][:, :, None])
        for zi, z in enumerate(self.multi_zones):
            add("zone.V", r["zone"][zi][None, :], c["V"][self.zone_channels[z], :])
        if self.merged_comfort:
            tc = c["T"]
            hc = c["H"] if self.heater else None
        else:
            p_idx = np.arange(h)[:, None] + np.arange(2)[None, :]           # (h, 2) grid point k + e
            tc = c["T"][:, p_idx]
            hc = c["H"][:, p_idx] if self.heater else None
        add("cLo.T", r["cLo"], tc)
        add("cHi.T", r["cHi"], tc)
        if self.heater:
            if not self.robust:
                add("cLo.H", r["cLo"], hc)
            add("cHi.H", r["cHi"], hc)
        if not self.merged_comfort:
            add("cLo.w", r["cLo"], c["w"][:, :, None])
            add("cHi.w", r["cHi"], c["w"][:, :, None])
        add("cLo.s", r["cLo"], c["scl"])
        add("cHi.s", r["cHi"], c["sch"])
        if self.merged_limits:
            add("cLo.l", r["cLo"], c["sll"])
            add("cHi.l", r["cHi"], c["slh"])
            return g
        add("lLo.T", r["lLo"], c["T"][:, 1:])
        add("lLo.s", r["lLo"], c["sl"])
        add("lHi.T", r["lHi"], c["T"][:, 1:])
        if self.heater:
            add("lHi.H", r["lHi"], c["H"][:, 1:])
        add("lHi.s", r["lHi"], c["sl"])
        return g

    # ------------------------------------------------------------------ numbers -> LP
    def entry_values(self, x: LpNumbers) -> dict[str, np.ndarray]:
        """The value of every structural entry, per group (the same order as the pattern)."""
        n, h = self.n, self.h
        nc = len(self.channel_rooms)
        nt = len(FAN_TANGENTS_M3_S) + 1
        ones_nh = np.ones((n, h))
        sig = np.asarray(x.sig, dtype=float)
        w_ret = 0.5 / n
        v: dict[str, np.ndarray] = {
            "dynT.T1": ones_nh, "dynT.T0": -x.phi, "dynT.u": -x.g_u, "dynT.V": -x.g_v,
            "hold.u1": np.ones(h - 1), "hold.u0": -np.ones(h - 1),
            "mixA.m": sig, "mixB.m": -sig,
            "mixA.T": np.repeat((-sig * x.r_min * w_ret)[:, None], 2 * n, axis=1),
            "mixB.T": np.repeat((sig * x.r_max * w_ret)[:, None], 2 * n, axis=1),
            "heat.q": np.ones(h), "heat.u": -x.g_heat * x.v_bar_total, "heat.m": x.g_heat * x.v_bar_total,
            "heat.V": np.broadcast_to(-x.g_heat * x.du_bar, (nc, h)),
            "cool.q": np.ones(h), "cool.u": x.g_cool * x.v_bar_total, "cool.m": -x.g_cool * x.v_bar_total,
            "cool.V": np.broadcast_to(x.g_cool * x.du_bar, (nc, h)),
            "zone.V": None,  # type: ignore[dict-item]   # filled per zone below
        }
        if self.move_blocking:
            v.update({"vhold.V1": np.ones((nc, h - 1)), "vhold.V0": -np.ones((nc, h - 1)),
                      "shold.S1": ones_nh[:, 1:], "shold.S0": -ones_nh[:, 1:]})
        if self.fan_tangent_rows:
            v.update({"fan.p": np.ones((h, nt)), "fan.V": np.broadcast_to(-2.0 * x.k_fan * x.v_tangent, (nc, h, nt))})
        if self.heater:
            v.update({"dynT.H": -x.psi, "dynT.S": -x.g_s, "dynH.H1": ones_nh, "dynH.H0": -x.b_n, "dynH.S": -x.l_s})
        shape = (n, h + 1) if self.merged_comfort else (n, h, 2)
        ones_c = np.ones(shape)
        v.update({"cLo.T": ones_c, "cHi.T": ones_c, "cLo.s": ones_c, "cHi.s": -ones_c})
        if self.heater:
            if not self.robust:
                v["cLo.H"] = ones_c
            v["cHi.H"] = ones_c
        if not self.merged_comfort:
            v["cLo.w"] = np.full(shape, -1.0 / P1)
            v["cHi.w"] = np.full(shape, -1.0 / P1)
        if self.merged_limits:
            v.update({"cLo.l": ones_c, "cHi.l": -ones_c})
            return v
        v.update({"lLo.T": ones_nh, "lLo.s": ones_nh, "lHi.T": ones_nh, "lHi.s": -ones_nh})
        if self.heater:
            v["lHi.H"] = ones_nh
        return v

    def assemble(self, x: LpNumbers) -> HighsLpArrays:
        """The LP of one subproblem (column-wise, in the fixed pattern)."""
        vals = self.entry_values(x)
        # every group's values written into its fixed slice of the pattern's entry list
        assert self.csc_order is not None                  # built with the layout
        flat = np.empty(self.csc_order.size)
        start = 0
        for name, rows, _ in self.entry_groups:
            arr = vals[name]
            stop = start + rows.size
            if arr is None:
                flat[start:stop] = 1.0
            elif np.size(arr) == rows.size:
                flat[start:stop] = np.ravel(arr)
            else:                                # pragma: no cover - a layout bug
                raise RuntimeError(f"LP entry group {name}: {np.size(arr)} values for {rows.size} entries")
            start = stop
        a_value = flat[self.csc_order]
        c, r = self.cols, self.rows
        n, h = self.n, self.h
        col_lo = np.full(self.n_cols, -INF)
        col_hi = np.full(self.n_cols, INF)
        cost = np.zeros(self.n_cols)
        col_lo[c["T"][:, 0]] = col_hi[c["T"][:, 0]] = x.t0_c
        if self.heater:
            col_lo[c["H"][:, 0]] = col_hi[c["H"][:, 0]] = 0.0
            col_lo[c["S"]] = 0.0
            col_hi[c["S"]] = x.heater_ub
            cost[c["S"]] = x.dt_h * x.q_he_kw[:, None]
        col_lo[c["V"]], col_hi[c["V"]] = x.v_lo, x.v_hi
        col_lo[c["u"]], col_hi[c["u"]] = x.u_lo, x.u_hi
        col_lo[c["m"]], col_hi[c["m"]] = x.m_lo, x.m_hi
        for q in ("qh", "qc", "pf") if self.fan_tangent_rows else ("qh", "qc"):
            col_lo[c[q]] = 0.0
            cost[c[q]] = x.dt_h
        offset = 0.0
        if not self.fan_tangent_rows:
            # k_f V^2 by its tangent at the iterate, dt k_f (2 V̄ V - V̄^2): exact at V̄, convex error k_f (V - V̄)^2
            cost[c["V"]] = x.dt_h * 2.0 * x.k_fan * x.v_bar_total[None, :]
            offset = -x.dt_h * x.k_fan * float(np.sum(x.v_bar_total ** 2))
        if self.fan:
            col_lo[c["w"]] = 0.0
            col_hi[c["w"]] = x.fan_ub
        for i, name in enumerate(("scl", "sch")):
            col_lo[c[name]] = 0.0
            col_hi[c[name]] = x.comfort_slack_ub[i]
            cost[c[name]] = x.comfort_slack_cost[i]
        if self.merged_limits:
            assert x.limit_slack_ub is not None and x.limit_slack_cost is not None   # merged limits carry them
            for i, name in enumerate(("sll", "slh")):
                col_lo[c[name]] = 0.0
                col_hi[c[name]] = x.limit_slack_ub[i]
                cost[c[name]] = x.limit_slack_cost[i]
        else:
            col_lo[c["sl"]] = 0.0
            cost[c["sl"]] = x.penalty_limits
        row_lo = np.full(self.n_rows, -INF)
        row_hi = np.full(self.n_rows, INF)
        row_lo[r["dynT"]] = row_hi[r["dynT"]] = x.rhs_dyn
        if self.heater:
            row_lo[r["dynH"]] = row_hi[r["dynH"]] = 0.0
        row_lo[r["hold"]], row_hi[r["hold"]] = x.hold_lo, x.hold_hi
        if self.move_blocking:
            if x.vhold_lo is None or x.vhold_hi is None:     # pragma: no cover - a solver bug
                raise RuntimeError("move-blocking layout without the blocks' row bounds")
            row_lo[r["vhold"]], row_hi[r["vhold"]] = x.vhold_lo, x.vhold_hi
            if self.heater:
                row_lo[r["shold"]], row_hi[r["shold"]] = x.shold_lo, x.shold_hi
        row_lo[r["mixA"]] = sig_tex(x, x.r_min)
        row_lo[r["mixB"]] = -sig_tex(x, x.r_max)
        row_lo[r["heat"]] = -x.g_heat * x.v_bar_total * x.du_bar
        row_lo[r["cool"]] = x.g_cool * x.v_bar_total * x.du_bar
        if self.fan_tangent_rows:
            row_lo[r["fan"]] = -x.k_fan * x.v_tangent ** 2
        if r["zone"].size:
            row_lo[r["zone"]], row_hi[r["zone"]] = x.zone_lo, x.zone_hi
        row_lo[r["cLo"]] = x.comfort_lo
        row_hi[r["cHi"]] = x.comfort_hi
        if not self.merged_limits:
            row_lo[r["lLo"]] = x.limit_lo
            row_hi[r["lHi"]] = x.limit_hi
        assert self.a_start is not None and self.a_index is not None   # built with the layout
        return HighsLpArrays(offset=offset, col_cost=cost, col_lower=col_lo, col_upper=col_hi, row_lower=row_lo, row_upper=row_hi,
                             a_start=self.a_start, a_index=self.a_index, a_value=a_value)

    def _entry_col(self, lp: "HighsLpArrays") -> np.ndarray:
        """Column of every entry of ``lp``: the layout's pattern, unless ``lp`` has its own (an LP read
        back from HiGHS lacks the entries HiGHS dropped as zeros)."""
        if lp.a_start is self.a_start:
            assert self.entry_col is not None        # set with the pattern
            return self.entry_col
        return np.repeat(np.arange(self.n_cols), np.diff(lp.a_start))

    def activity(self, lp: "HighsLpArrays", col: np.ndarray) -> np.ndarray:
        """Row activities A x of ``lp`` at the column values ``col`` (n_rows,)."""
        return np.bincount(lp.a_index, weights=lp.a_value * col[self._entry_col(lp)], minlength=self.n_rows)

    def droppable_activity(self, lp: "HighsLpArrays", col: np.ndarray) -> np.ndarray:
        """Row activities of ``lp`` at ``col`` for the comfort and room-limit rows (the rows rows-by-need may
        leave out), NaN for every other row: what deciding which rows to keep, and checking the rows left
        out, needs. The same sums as ``activity`` (the same entries in the same order), on ~half the entries."""
        if lp.a_start is not self.a_start:           # an LP read back from HiGHS has its own pattern
            out = self.activity(lp, col)
            out[~self.droppable_rows] = np.nan       # type: ignore[operator]  # set with the pattern
            return out
        if self._droppable_entries is None:
            assert self.droppable_rows is not None and self.entry_col is not None and self.a_index is not None
            sel = np.flatnonzero(self.droppable_rows[self.a_index])
            self._droppable_entries = (sel, self.a_index[sel], self.entry_col[sel])
        sel, rows, cols = self._droppable_entries
        out = np.bincount(rows, weights=lp.a_value[sel] * col[cols], minlength=self.n_rows)
        out[~self.droppable_rows] = np.nan           # type: ignore[operator]  # set with the pattern
        return out

    def restrict(self, lp: "HighsLpArrays", row_keep: np.ndarray) -> tuple[np.ndarray, "HighsLpArrays"]:
        """The LP with only the rows ``row_keep`` (bool, n_rows) and without the slack columns that
        appear in no kept row (docs/mpc.md §3, rows by need); returns (kept columns, the smaller LP).

        A dropped slack column is 0 in the full LP's solution whenever the dropped rows hold there
        (its cost is >= 0 and it enters no kept row), so the smaller LP's optimum is the full LP's
        whenever its solution satisfies the dropped rows (``scp.ScpSolver`` checks that)."""
        key = (id(lp.a_start), lp.a_index.size, row_keep.tobytes())
        if self._restrict_memo is not None and self._restrict_memo[0] == key:
            col_keep, entry_kept, a_start, a_index = self._restrict_memo[1]      # same rows, same pattern
        else:
            entry_col = self._entry_col(lp)
            entry_kept = row_keep[lp.a_index]
            assert self.slack_cols is not None
            col_keep = ~self.slack_cols | (np.bincount(entry_col, weights=entry_kept, minlength=self.n_cols) > 0)
            entry_kept &= col_keep[entry_col]
            row_pos = np.cumsum(row_keep) - 1
            counts = np.bincount(entry_col[entry_kept], minlength=self.n_cols)[col_keep]
            a_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
            a_index = row_pos[lp.a_index[entry_kept]].astype(np.int32)
            if lp.a_start is self.a_start:
                self._restrict_memo = (key, (col_keep, entry_kept, a_start, a_index))
        sub = HighsLpArrays(offset=lp.offset, col_cost=lp.col_cost[col_keep], col_lower=lp.col_lower[col_keep],
                            col_upper=lp.col_upper[col_keep], row_lower=lp.row_lower[row_keep],
                            row_upper=lp.row_upper[row_keep], a_start=a_start, a_index=a_index,
                            a_value=lp.a_value[entry_kept])
        return col_keep, sub

    def v_column_entries(self, x: LpNumbers) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows, channel-flow column position (nc*H order), value) of every V entry: the V columns alone,
        for reduced costs at another linearisation without assembling the whole LP."""
        vals = self.entry_values(x)
        rows, pos, out = [], [], []
        v0 = int(self.cols["V"].ravel()[0])
        for name, r_, c_ in self.entry_groups:
            if name.endswith(".V"):
                arr = vals[name]
                rows.append(r_)
                pos.append(c_ - v0)
                out.append(np.ones(r_.size) if arr is None else np.broadcast_to(arr, arr.shape).ravel())
        return np.concatenate(rows), np.concatenate(pos), np.concatenate(out)


def _nearer_bound_status(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """HiGHS status of a variable made nonbasic without a value: at its lower bound if finite, else
    at its upper bound."""
    return np.where(np.isfinite(lower), 0, 2).astype(np.int64)


def sig_tex(x: LpNumbers, r: float) -> np.ndarray:
    """sigma (1 - r) T_ex: the outdoor-air part of the mixing rows (T_mx = r T_ret + (1 - r) T_ex)."""
    return np.asarray(x.sig, float) * (1.0 - r) * x.t_out_c
