"""A multi-panel overview PNG of one run (matplotlib, Agg backend; no global pyplot state).

Panels, sharing the time axis (local standard time):
1. room temperatures T_oc (solid) and T_un (dashed) with the comfort band shaded;
2. occupancy: actual per room (bars) and, when recorded, the first step of each predicted-
   occupancy forecast (thin grey bars);
3. linear PMV (Eq. 11), bold where occupied, with the PMV bounds shaded;
4. SPOT: fan air speed (summer) and/or heater duty (winter), one colour-coded row per room;
5. AHU supply temperature u, outdoor temperature and return (mean T_un);
6. supply flow per room (stacked; the top is the zone flow);
7. recirculated fraction r;
8. power breakdown (stacked) with each component's energy in the legend.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.dates import AutoDateLocator, ConciseDateFormatter, date2num
from matplotlib.figure import Figure

from thermalsim.analysis.timeseries import tick_times
from thermalsim.metrics.kpis import ComfortSeries, comfort_series, energy_kwh
from thermalsim.outputs import atomic_path
from thermalsim.recording.rundata import RunData

__all__ = ["plot_run"]

_BAND_COLOR = "#2ca02c"
_POWER_COLORS = {"heating": "#d62728", "cooling": "#1f77b4", "fan": "#7f7f7f", "SPOT heaters": "#ff7f0e"}


def _room_colors(n: int) -> list[str]:
    base = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf"]
    return [base[i % len(base)] for i in range(n)]


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of a 1-D bool array."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _legend(ax, **kw) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8,
                  frameon=False, borderaxespad=0.0, **kw)


def _fmt_kpi(kpis: Mapping[str, float], key: str, fmt: str) -> str:
    v = kpis.get(key, float("nan"))
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def plot_run(run: RunData, png_path: str | Path, *, kpis: Mapping[str, float] | None = None,
             dpi: int = 100, comfort: ComfortSeries | None = None) -> Path:
    """Draw the overview of ``run`` into ``png_path`` (PNG, written crash-safe). ``kpis`` (from
    compute_kpis) are quoted in the title when given; ``comfort`` is the run's PMV (computed
    here when not given). Returns the path written."""
    n, nr = run.n_ticks, len(run.room_ids)
    if n == 0:
        raise ValueError(f"run {run.run_id} has no ticks to plot")
    t = tick_times(run)
    t_edges = np.concatenate([t, [t[-1] + np.timedelta64(run.tick_s, "s")]])
    colors = _room_colors(nr)
    occ = np.asarray(run.occupied).astype(bool)
    pmv = (comfort if comfort is not None else comfort_series(run)).pmv

    fig = Figure(figsize=(13.5, 19.5), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    fan = np.asarray(run.fan_speed_m_s, dtype=float)
    heat = np.asarray(run.heater_duty, dtype=float)
    spot_layers = [(name, values) for name, values in (("fan", fan), ("heater", heat))
                   if np.nanmax(values, initial=0.0) > 0]
    spot_rows = max(1, nr * len(spot_layers))
    ratios = [3.0, 0.35 * nr + 0.6, 2.2, 0.3 * spot_rows + 0.6, 1.6, 1.5, 0.7, 2.0]
    axes = fig.subplots(len(ratios), 1, sharex=True, gridspec_kw={"height_ratios": ratios})
    a_t, a_o, a_p, a_s, a_u, a_v, a_r, a_w = axes

    # 1. temperatures -----------------------------------------------------------------------
    bands = sorted({(float(lo), float(hi)) for lo, hi in zip(np.broadcast_to(run.t_low_c, (nr,)),
                                                              np.broadcast_to(run.t_high_c, (nr,)))})
    for lo, hi in bands:
        a_t.axhspan(lo, hi, color=_BAND_COLOR, alpha=0.13, lw=0, label=f"comfort band {lo:g}-{hi:g} \u00b0C")
    for r, room in enumerate(run.room_ids):
        a_t.plot(t, run.t_oc_c[:, r], color=colors[r], lw=1.3, label=f"{room} T_oc")
        a_t.plot(t, run.t_un_c[:, r], color=colors[r], lw=0.9, ls="--", alpha=0.75)
    a_t.plot([], [], color="k", lw=0.9, ls="--", label="T_un (dashed)")
    a_t.set_ylabel("room temperature [\u00b0C]")
    a_t.set_title("Room temperatures: occupied region T_oc (solid), rest of the room T_un (dashed)",
                  fontsize=10, loc="left")
    a_t.grid(alpha=0.3)
    _legend(a_t)

    # 2. occupancy ---------------------------------------------------------------------------
    tick_days = run.tick_s / 86400.0
    x0 = date2num(t[0])
    for r in range(nr):
        spans = [(x0 + a * tick_days, (b - a) * tick_days) for a, b in _spans(occ[:, r])]
        a_o.broken_barh(spans, (r - 0.32, 0.5), facecolors=colors[r],
                        label="actual occupancy" if r == 0 else None)
    if run.predicted_occupancy:
        step_days = run.forecast_step_s / 86400.0
        first = True
        for k in sorted(run.predicted_occupancy):
            pred = np.asarray(run.predicted_occupancy[k])
            if pred.ndim != 2 or pred.shape[1] == 0:
                continue
            xs = x0 + k * tick_days
            for r in range(min(nr, pred.shape[0])):
                if pred[r, 0]:
                    a_o.broken_barh([(xs, step_days)], (r + 0.22, 0.14), facecolors="0.45",
                                    label="predicted (1st step of each forecast)" if first else None)
                    first = False
    a_o.set_yticks(range(nr), run.room_ids)
    a_o.set_ylim(nr - 0.5, -0.6)
    a_o.set_title("Occupancy", fontsize=10, loc="left")
    a_o.grid(axis="x", alpha=0.3)
    _legend(a_o)

    # 3. PMV ----------------------------------------------------------------------------------
    pbands = sorted({(float(lo), float(hi)) for lo, hi in zip(np.broadcast_to(run.pmv_low, (nr,)),
                                                               np.broadcast_to(run.pmv_high, (nr,)))})
    for lo, hi in pbands:
        a_p.axhspan(lo, hi, color=_BAND_COLOR, alpha=0.13, lw=0, label=f"PMV bounds [{lo:.3f}, {hi:.3f}]")
    for r, room in enumerate(run.room_ids):
        a_p.plot(t, pmv[:, r], color=colors[r], lw=0.6, alpha=0.35)
        a_p.plot(t, np.where(occ[:, r], pmv[:, r], np.nan), color=colors[r], lw=1.6, label=room)
    occ_pmv = pmv[occ & np.isfinite(pmv)]
    lo_y = min([b[0] for b in pbands] + ([float(occ_pmv.min())] if occ_pmv.size else []))
    hi_y = max([b[1] for b in pbands] + ([float(occ_pmv.max())] if occ_pmv.size else []))
    pad = max(0.15, 0.08 * (hi_y - lo_y))
    a_p.set_ylim(lo_y - pad, hi_y + pad)  # the occupied range: values while empty may fall outside
    a_p.set_ylabel("linear PMV [-]")
    a_p.set_title("Linear PMV (Eq. 11): bold while occupied, faint while empty (y range fitted to the "
                  "occupied samples)", fontsize=10, loc="left")
    a_p.grid(alpha=0.3)
    _legend(a_p)

    # 4. SPOT (raster: one row per room and device, colour = fan speed or heater duty) --------
    cmaps = {"fan": ("Blues", 0.0, 1.25, "fan air speed [m/s]"), "heater": ("Oranges", 0.0, 1.0, "heater duty [-]")}
    x_edges = date2num(t_edges)
    labels: list[str] = []
    for li, (name, values) in enumerate(spot_layers):
        cmap, vmin, vmax, clabel = cmaps[name]
        y_edges = np.arange(li * nr, (li + 1) * nr + 1) - 0.5
        shown = np.ma.masked_where(~(values > 0), values).T  # off (0) and NaN stay white
        mesh = a_s.pcolormesh(x_edges, y_edges, shown, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat",
                              rasterized=True)
        h = 1.0 / len(spot_layers)
        cax = a_s.inset_axes([1.012, 1.0 - (li + 1) * h + 0.08 * h, 0.012, 0.84 * h])
        cb = fig.colorbar(mesh, cax=cax)
        cb.set_label(clabel, fontsize=8)
        cb.ax.tick_params(labelsize=7)
        labels += [f"{room} {name}" for room in run.room_ids]
    if spot_layers:
        a_s.set_yticks(range(len(labels)), labels, fontsize=8)
        a_s.set_ylim(len(labels) - 0.5, -0.5)
        a_s.set_title("SPOT personal " + " and ".join(n for n, _ in spot_layers) + " (white = off)",
                      fontsize=10, loc="left")
    else:
        a_s.text(0.5, 0.5, "SPOT not used (fan speed and heater duty are 0 throughout)", ha="center",
                 va="center", transform=a_s.transAxes, fontsize=9, color="0.4")
        a_s.set_yticks([])
        a_s.set_title("SPOT personal fan / heater", fontsize=10, loc="left")
    a_s.grid(axis="x", alpha=0.3)

    # 5. supply and outdoor temperature ----------------------------------------------------
    a_u.plot(t, run.supply_temp_c, color="k", lw=1.4, drawstyle="steps-post", label="supply u")
    a_u.plot(t, run.t_out_c, color="#1f77b4", lw=1.2, label="outdoor T_ex")
    a_u.plot(t, np.asarray(run.t_un_c, dtype=float).mean(axis=1), color="0.5", lw=1.0, ls="--",
             label="return (mean T_un)")
    a_u.set_ylabel("[\u00b0C]")
    a_u.set_title("AHU supply temperature, outdoor and return air", fontsize=10, loc="left")
    a_u.grid(alpha=0.3)
    _legend(a_u)

    # 6-7. flows and recirculation ----------------------------------------------------------------------------------
    flows = np.asarray(run.room_flow_m3_s, dtype=float)
    base = np.zeros(n)
    for r, room in enumerate(run.room_ids):
        top = base + flows[:, r]
        a_v.fill_between(t, base, top, step="post", color=colors[r], alpha=0.55, lw=0, label=f"{room}")
        base = top
    a_v.plot(t, base, color="k", lw=0.8, drawstyle="steps-post", label="zone total V")
    a_v.set_ylabel("supply flow [m\u00b3/s]")
    a_v.set_ylim(bottom=0.0)
    a_v.set_title("Supply air flow per room (stacked; the top is the zone flow V)", fontsize=10, loc="left")
    a_v.grid(alpha=0.3)
    _legend(a_v)
    a_r.plot(t, run.recirc_fraction, color="#9467bd", lw=1.3, drawstyle="steps-post", label="r")
    a_r.set_ylim(-0.05, 1.05)
    a_r.set_yticks([0.0, 0.5, 1.0])
    a_r.set_ylabel("r [-]")
    a_r.set_title("Recirculated fraction of the return air", fontsize=10, loc="left")
    a_r.grid(alpha=0.3)
    _legend(a_r)

    # 8. power ----------------------------------------------------------------------------------
    comps = {"heating": run.heating_kw, "cooling": run.cooling_kw, "fan": run.fan_kw,
             "SPOT heaters": run.spot_heater_kw}
    base = np.zeros(n)
    for name, p in comps.items():
        p = np.asarray(p, dtype=float)
        top = base + p
        a_w.fill_between(t, base, top, step="post", color=_POWER_COLORS[name], alpha=0.7, lw=0,
                         label=f"{name} ({energy_kwh(p, run.tick_s):.1f} kWh)")
        base = top
    a_w.plot(t, run.power_kw, color="k", lw=0.7, drawstyle="steps-post",
             label=f"total ({energy_kwh(run.power_kw, run.tick_s):.1f} kWh)")
    a_w.set_ylabel("power [kW]")
    a_w.set_title("Power (Eq. 8) and energy over the plotted window (Eq. 10)", fontsize=10, loc="left")
    a_w.grid(alpha=0.3)
    _legend(a_w)

    loc = AutoDateLocator()
    a_w.xaxis.set_major_locator(loc)
    a_w.xaxis.set_major_formatter(ConciseDateFormatter(loc))
    a_w.set_xlim(t_edges[0], t_edges[-1])
    a_w.set_xlabel("local standard time")

    md = run.metadata or {}
    controller = md.get("controller", {}).get("kind") if isinstance(md.get("controller"), dict) else md.get("controller")
    head = f"{run.run_id}  |  {run.season}, from {run.start_date}, {run.n_days:g} day(s), tick {run.tick_s} s"
    if controller:
        head += f"  |  controller {controller}"
    if not run.complete:
        head += "  |  INCOMPLETE RECORDING"
    if kpis:
        head += ("\nE = " + _fmt_kpi(kpis, "ener_tot_kwh", ".1f") + " kWh   D% pooled = "
                 + _fmt_kpi(kpis, "disc_pct_pooled", ".1f") + " %   (tol 0.01 K: "
                 + _fmt_kpi(kpis, "disc_pct_pooled_tol001", ".1f") + " %)   tdis = "
                 + _fmt_kpi(kpis, "tdis_kh", ".2f") + " K\u00b7h/room")
        if "disc_pct_iso_pooled" in kpis:
            head += "   ISO D% = " + _fmt_kpi(kpis, "disc_pct_iso_pooled", ".1f") + " %"
    fig.suptitle(head, fontsize=11, color="firebrick" if not run.complete else "black")
    out = Path(png_path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    return out
