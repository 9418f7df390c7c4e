"""Outputs of a calibration: a building TOML the plant loads, tables, a plot, a Markdown report."""
from __future__ import annotations

import csv
import json
import logging
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from thermalsim import outputs
from thermalsim.building import building_from_dict
from thermalsim.calibrate.crossval import CrossValidationResult
from thermalsim.calibrate.data import CalibrationData
from thermalsim.calibrate.fit import FitResult
from thermalsim.calibrate.model import plant_params
from thermalsim.timeparse import format_period

log = logging.getLogger(__name__)

#: The paper's reported validation error (Jain et al. 2018, §4): RMSE 1.52 degC, sigma 0.18 degC.
PAPER_RMSE_C = 1.52
PAPER_RMSE_SD_C = 0.18


@dataclass(frozen=True)
class Alternative:
    """A cross-validated alternative configuration shown next to the primary one."""

    label: str
    cv: CrossValidationResult
    fit: FitResult | None = None


@dataclass(frozen=True)
class ReportInputs:
    """Everything a report is made of."""

    data: CalibrationData
    fit: FitResult
    cv: CrossValidationResult
    mapping_source: str
    heating_description: str
    two_region: FitResult | None = None
    alternatives: Sequence[Alternative] = ()
    n_boot: int = 0
    command: str = ""
    notes: Sequence[str] = field(default_factory=tuple)


def step_label(step_s: float) -> str:
    """A sampling step as an adjective: 3600 -> '1-h', 900 -> '15-min', 30 -> '30-s'."""
    return format_period(step_s, adjective=True)


def _num(v: float) -> str:
    """A TOML float literal with 6 significant digits."""
    if not math.isfinite(v):
        raise ValueError(f"cannot write non-finite parameter {v!r} to a building file")
    return repr(float(f"{v:.6g}"))


def building_toml_text(fit: FitResult, *, name: str, room_id: str = "room1", zone_id: str = "zone1",
                       header: Sequence[str] = (), two_region: FitResult | None = None) -> str:
    """A building TOML (docs/scenario-format.md, "Building files") with one zone, one room and the fitted parameters.

    The plant's per-room ``params`` receive C, alpha_ex and the load split q_oc = q_ap = Q/2.
    The heating gain and solar aperture have no counterpart in the VAV plant (it heats with
    its AHU) and are written as comments only. Two-region C_oc / alpha_in are written only if
    the two-region fit found them identifiable; otherwise the paper's values stay.
    """
    pp = plant_params(fit.spec, fit.theta)
    params = {"c_room_kj_k": pp.c_room_kj_k, "alpha_ex_kw_k": pp.alpha_ex_kw_k, "q_oc_kw": pp.q_oc_kw,
              "q_ap_kw": pp.q_ap_kw}
    lines = [f"# {h}" if h else "#" for h in header]
    extra = []
    if "heating_gain" in fit.names:
        e = fit.estimate("heating_gain")
        extra.append(f"#   heating_gain = {e.value:.6g} {e.unit}  (not representable in the VAV plant)")
    if "solar_aperture_m2" in fit.names:
        e = fit.estimate("solar_aperture_m2")
        extra.append(f"#   solar_aperture_m2 = {e.value:.6g} m2  (not representable in the plant)")
    if two_region is not None:
        ok = [n for n in ("c_oc_kj_k", "alpha_in_kw_k") if two_region.estimate(n).identifiable]
        if len(ok) == 2 and two_region.value("c_oc_kj_k") < pp.c_room_kj_k:
            params["c_oc_kj_k"] = two_region.value("c_oc_kj_k")
            params["alpha_in_kw_k"] = two_region.value("alpha_in_kw_k")
            extra.append("#   c_oc_kj_k, alpha_in_kw_k: from the two-region fit (identifiable)")
        else:
            extra.append("#   c_oc_kj_k, alpha_in_kw_k: NOT identifiable from this data; paper values kept")
    if extra:
        lines += ["# Fitted but not used by the plant / notes:"] + extra
    body = ", ".join(f"{k} = {_num(v)}" for k, v in params.items())
    lines += [
        "", "[building]", f'name = "{name}"', "",
        "[[zones]]", f'id = "{zone_id}"', 'damper = "equal-split"',
        "rooms = [", f'  {{ id = "{room_id}", params = {{ {body} }} }},', "]", "",
    ]
    return "\n".join(lines)


def write_building_toml(path: Path, text: str) -> Path:
    """Check the text loads as a building (thermalsim.building) and write it (crash-safe)."""
    building_from_dict(tomllib.loads(text), path)
    return outputs.write_text(path, text)


def _fmt(v: float, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if math.isinf(v):
        return "∞"
    return f"{v:.{digits}g}"


def parameter_rows(fit: FitResult, model: str) -> list[dict[str, object]]:
    """One dict per parameter (for parameters.csv)."""
    rows = []
    for e in fit.estimates:
        rows.append({"model": model, "name": e.name, "unit": e.unit, "value": e.value, "se": e.se,
                     "rel_se": e.rel_se if e.se == e.se else float("nan"), "ci95_low": e.ci_low, "ci95_high": e.ci_high,
                     "boot_low": e.boot_low, "boot_high": e.boot_high, "boot_sd": e.boot_sd, "status": e.status,
                     "description": e.description})
    for q in fit.derived():
        rows.append({"model": model, "name": q.name, "unit": q.unit, "value": q.value, "se": q.se,
                     "rel_se": abs(q.se / q.value) if q.value else float("nan"), "ci95_low": q.value - 1.96 * q.se,
                     "ci95_high": q.value + 1.96 * q.se, "boot_low": q.boot_low, "boot_high": q.boot_high,
                     "boot_sd": float("nan"), "status": "derived (anchor-free)", "description": q.description})
    return rows


def write_csv(path: Path, rows: list[dict[str, object]]) -> Path:
    """Write rows as CSV, crash-safe (a temporary name renamed when complete)."""
    with outputs.atomic_path(path) as tmp:
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return path


def fold_rows(cv: CrossValidationResult) -> list[dict[str, object]]:
    """One dict per fold (for folds.csv)."""
    names = cv.spec.names()
    rows = []
    for f in cv.folds:
        r: dict[str, object] = {"fold": f.index, "validation_days": " ".join(f.validation_days), "rmse_c": f.rmse_c,
                                "persistence_rmse_c": f.persistence_rmse_c, "train_rmse_c": f.train_rmse_c,
                                "day_rmse_c": " ".join(f"{x:.4f}" for x in f.day_rmse_c)}
        r.update({n: v for n, v in zip(names, f.theta)})
        rows.append(r)
    return rows


def plot_validation(path: Path, data: CalibrationData, cv: CrossValidationResult, title: str) -> Path:
    """Predicted-vs-measured figure (PNG, matplotlib Agg): time series, scatter, fold RMSEs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 8.5))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.1, 1.0])
    ax_t = fig.add_subplot(gs[0, :])
    days = np.array([np.datetime64(d) for d in data.day_labels])
    offs = (np.arange(data.n_per_day) * data.step_s).astype("timedelta64[s]")
    for i, d in enumerate(days):
        t = d + offs
        ax_t.plot(t, data.t_room_c[i], color="k", lw=1.2, label="measured" if i == 0 else None)
        ax_t.plot(t, cv.prediction_c[i], color="tab:red", ls="--", lw=1.2,
                  label=f"simulated (mean over the folds validating the day)" if i == 0 else None)
    ax_t.set_ylabel("room temperature [°C]")
    ax_t.set_title(title, fontsize=10)
    ax_t.legend(loc="upper left", fontsize=8)
    ax_t.grid(alpha=0.3)
    ax_s = fig.add_subplot(gs[1, 0])
    mask = data.score_mask() & np.isfinite(cv.prediction_c)
    meas, pred = data.t_room_c[mask], cv.prediction_c[mask]
    ax_s.scatter(meas, pred, s=4, alpha=0.35, color="tab:blue")
    lo, hi = float(min(meas.min(), pred.min())), float(max(meas.max(), pred.max()))
    ax_s.plot([lo, hi], [lo, hi], color="k", lw=0.8)
    ax_s.set_xlabel("measured [°C]")
    ax_s.set_ylabel("simulated (validation) [°C]")
    ax_s.set_title(f"all validation samples, RMSE {np.sqrt(np.mean((pred - meas) ** 2)):.2f} K", fontsize=9)
    ax_s.grid(alpha=0.3)
    ax_f = fig.add_subplot(gs[1, 1])
    r = cv.fold_rmse_c
    base = np.array([f.persistence_rmse_c for f in cv.folds])
    x = np.arange(r.size)
    ax_f.plot(x, r, "o", color="tab:red", ms=4, label=f"model, mean {cv.mean_rmse_c:.2f} (σ {cv.sd_rmse_c:.2f}) K")
    ax_f.plot(x, base, "s", color="tab:gray", ms=3, mfc="none",
              label=f"persistence, mean {cv.persistence_mean_rmse_c:.2f} K")
    ax_f.axhspan(PAPER_RMSE_C - PAPER_RMSE_SD_C, PAPER_RMSE_C + PAPER_RMSE_SD_C, color="tab:green", alpha=0.15)
    ax_f.axhline(PAPER_RMSE_C, color="tab:green", lw=1, label=f"paper {PAPER_RMSE_C} (σ {PAPER_RMSE_SD_C}) K")
    ax_f.set_xlabel("fold")
    ax_f.set_ylabel("fold RMSE [K]")
    ax_f.set_ylim(0, max(PAPER_RMSE_C + 0.3, float(np.nanmax(np.r_[r, base])) * 1.1))
    ax_f.set_title(f"leave-{cv.p}-out: {len(cv.folds)} of {cv.n_combinations} folds", fontsize=9)
    ax_f.legend(fontsize=8)
    ax_f.grid(alpha=0.3)
    fig.tight_layout()
    try:
        with outputs.atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)
    return path


def at_bound_notes(fit: FitResult) -> list[str]:
    """One line per fitted parameter that ended on a bound of its box (empty if none)."""
    out = []
    for e in fit.estimates:
        if e.at_bound and not e.fixed:
            bound = e.upper if e.bound_side == "upper" else e.lower
            out.append(f"{e.name} is at its {e.bound_side or ''} bound {bound:g} {e.unit}: the data push it beyond the "
                       "box, so the value is the bound's, not an estimate (it is not identifiable); widen the bounds "
                       f"with --bound {e.name}=LO:HI or [bounds] {e.name} = [lo, hi] in the mapping, or fix it "
                       f"(--fix {e.name}=VALUE) if it is known")
    return out


def _param_table(fit: FitResult, boot: bool) -> list[str]:
    head = "| parameter | value | unit | bounds | SE (Jacobian) | 95 % CI (Jacobian) |"
    sep = "|---|---:|---|---|---:|---|"
    if boot:
        head += " 95 % day bootstrap |"
        sep += "---|"
    head += " status |"
    sep += "---|"
    out = [head, sep]
    for e in fit.estimates:
        ci = "–" if e.fixed or not np.isfinite(e.se) else f"[{_fmt(e.ci_low)}, {_fmt(e.ci_high)}]"
        box = "–" if e.fixed or not np.isfinite(e.lower) else f"[{_fmt(e.lower)}, {_fmt(e.upper)}]"
        row = f"| `{e.name}` | {_fmt(e.value)} | {e.unit} | {box} | {_fmt(e.se, 2)} | {ci} |"
        if boot:
            row += " – |" if e.fixed else f" [{_fmt(e.boot_low)}, {_fmt(e.boot_high)}] |"
        out.append(row + f" {e.status} |")
    return out


def _cv_row(label: str, cv: CrossValidationResult) -> str:
    return (f"| {label} | {cv.mean_rmse_c:.3f} | {cv.sd_rmse_c:.3f} | {cv.day_mean_rmse_c:.3f} | "
            f"{cv.day_sd_rmse_c:.3f} | {cv.persistence_mean_rmse_c:.3f} | {100 * cv.skill:+.1f} % |")


def two_region_reasons(t: FitResult) -> list[str]:
    """Plain-language reasons why C_oc / alpha_in are (not) identifiable in a two-region fit."""
    out = []
    q = t.estimate("q_oc_kw")
    if q.at_bound and q.value <= t.spec.parameters()[t.names.index("q_oc_kw")].lower:
        out.append("Q_oc is at its lower bound 0, so Delta = 0 at all times and C_oc, alpha_in have no effect "
                   "on the measured temperature.")
    w = t.weakest_direction
    if "c_oc_kj_k" in w and "alpha_in_kw_k" in w and abs(abs(w["c_oc_kj_k"]) - abs(w["alpha_in_kw_k"])) < 0.05 \
            and abs(w["c_oc_kj_k"]) > 0.5:
        out.append("The weakest direction scales C_oc and alpha_in together: the data see only their ratio "
                   "C_oc/alpha_in (the time constant of the occupied region).")
    if t.spec.sensor == "t_un":
        out.append("With one room-air sensor (t_un) the occupied region acts on the output only through the heat "
                   "alpha_in Delta it passes to the room, i.e. Q_oc O low-pass filtered with time constant "
                   "C_oc/alpha_in: C_oc and alpha_in cannot be separated (structural), whatever the noise.")
    else:
        out.append("With one occupied-region sensor (t_oc) the output sees essentially Q_ap + Q_oc (slowly, through "
                   "the room), Q_oc/alpha_in and C_oc/alpha_in (the fast offset Delta): at least one combination of "
                   "the four two-region parameters stays free (a second sensor or a known Q_oc is needed).")
    return out


def markdown_report(inp: ReportInputs, files: dict[str, str]) -> str:
    """The Markdown validation report."""
    d, f, cv = inp.data, inp.fit, inp.cv
    spec = f.spec
    anchor = ", ".join(f"`{k}` = {v:g}" for k, v in spec.fixed.items()) or "none (all parameters free)"
    lines = [
        f"# Calibration report — {Path(d.source).name}", "",
        f"- data: `{d.source}` via mapping `{inp.mapping_source}`",
        f"- days used: {d.n_days} ({d.day_labels[0]} .. {d.day_labels[-1]}), step {d.step_s:g} s"
        f" (file sampled every {d.file_step_s or d.step_s:g} s, {'detected from the timestamps' if d.step_detected else 'declared'}), "
        f"plant tick {spec.plant_tau_s:g} s ({spec.substeps(d.step_s)} Euler steps per sample, inputs held per sample)",
    ]
    for day, why in d.dropped:
        lines.append(f"- dropped {day}: {why}")
    lines += [
        f"- heating/cooling input: {inp.heating_description}",
        f"- solar extension: {'on' if spec.solar else 'off'}; "
        f"occupancy column: {'yes' if d.has_occupancy else 'no (O = 1)'}",
        f"- model: {'single-region Eq. 1' if spec.region == 'single' else 'two-region'}, fitted by free-run "
        f"simulation error (each day from its measured initial temperature), scipy least_squares (TRF, bounds)",
        f"- anchor: {anchor} (only ratios are identifiable from temperatures, see docs/calibration.md)",
    ]
    if inp.command:
        lines.append(f"- command: `{inp.command}`")
    lines += ["", f"## Leave-{cv.p}-out cross-validation", "",
              f"{len(cv.folds)} of C({cv.n_days}, {cv.p}) = {cv.n_combinations} folds "
              f"({'exhaustive' if cv.exhaustive else f'seeded random subset, seed {cv.seed}'}). "
              "Fold RMSE pooled over the fold's validation samples; σ over folds (ddof 1). "
              "Day RMSE over every (fold, validation day). Persistence: temperature held at its initial value.", "",
              "| configuration | fold RMSE mean [K] | σ [K] | day RMSE mean [K] | σ [K] "
              "| persistence fold RMSE [K] | skill vs persistence |",
              "|---|---:|---:|---:|---:|---:|---:|",
              _cv_row("**primary**", cv)]
    for a in inp.alternatives:
        lines.append(_cv_row(a.label, a.cv))
    lines += [f"| paper (Jain et al. 2018, §4) | {PAPER_RMSE_C} | {PAPER_RMSE_SD_C} | | | | |", "",
              f"Training fit on all {d.n_days} days: free-run RMSE {f.rmse_c:.3f} K; one-step-ahead ({step_label(d.step_s)}) "
              f"RMSE {f.one_step_rmse_c:.3f} K — the latter shown only to make the point that it says nothing.", ""]
    lines += ["## Fitted parameters (all usable days)", ""]
    lines += _param_table(f, inp.n_boot > 0)
    notes = at_bound_notes(f)
    if notes:
        lines += ["", "**Parameters at a bound:**", ""] + [f"- {n}" for n in notes]
    if inp.n_boot:
        lines += ["", f"Day bootstrap: {inp.n_boot} refits on days resampled with replacement."]
    lines += ["", "Anchor-free combinations (do not depend on the fixed parameter):", "",
              "| quantity | value | unit | SE (delta method) | 95 % day bootstrap | meaning |",
              "|---|---:|---|---:|---|---|"]
    for q in f.derived():
        boot = "–" if q.boot_low != q.boot_low else f"[{_fmt(q.boot_low)}, {_fmt(q.boot_high)}]"
        lines.append(f"| `{q.name}` | {_fmt(q.value)} | {q.unit} | {_fmt(q.se, 2)} | {boot} | {q.description} |")
    lines += ["", f"Identifiability: condition number of the relative-sensitivity Jacobian "
                  f"{_fmt(f.condition_number, 3)}; weakest direction "
                  + ", ".join(f"{k} {v:+.2f}" for k, v in f.weakest_direction.items()) + "."]
    if inp.two_region is not None:
        t = inp.two_region
        ok = all(t.estimate(n).identifiable for n in ("c_oc_kj_k", "alpha_in_kw_k"))
        verdict = ("C_oc and alpha_in ARE identifiable" if ok
                   else f"C_oc and alpha_in are NOT identifiable from this data (one {t.spec.sensor} sensor)")
        lines += ["", f"## Two-region model (sensor = {t.spec.sensor})", "",
                  f"Verdict: **{verdict}**; condition number {_fmt(t.condition_number, 3)}, "
                  f"free-run RMSE {t.rmse_c:.3f} K (single region {f.rmse_c:.3f} K). Weakest direction: "
                  + ", ".join(f"{k} {v:+.2f}" for k, v in t.weakest_direction.items()) + ".", ""]
        lines += [f"- {why}" for why in two_region_reasons(t)] + [""]
        lines += _param_table(t, False)
    lines += ["", "## Per-fold results", "", "| fold | validation days | RMSE [K] | persistence [K] | training RMSE [K] |",
              "|---:|---|---:|---:|---:|"]
    for fr in cv.folds:
        lines.append(f"| {fr.index} | {' '.join(x[5:] for x in fr.validation_days)} | {fr.rmse_c:.3f} | "
                     f"{fr.persistence_rmse_c:.3f} | {fr.train_rmse_c:.3f} |")
    for n in inp.notes:
        lines += ["", n]
    lines += ["", "## Files", ""] + [f"- `{v}`: {k}" for k, v in files.items()] + [""]
    return "\n".join(lines)


def write_report(out_dir: Path, inp: ReportInputs, *, building_name: str, room_id: str = "room1") -> dict[str, Path]:
    """Write calibrated-building.toml, parameters.csv, folds.csv, summary.json, validation.png, report.md."""
    outputs.ensure_dir(out_dir)
    d, f, cv = inp.data, inp.fit, inp.cv
    header = [
        f"Calibrated by `thermalsim calibrate` from {Path(d.source).name} (mapping {Path(inp.mapping_source).name}).",
        f"Single-region Eq. 1 fitted by free-run simulation error at the plant tick {f.spec.plant_tau_s:g} s;",
        f"leave-{cv.p}-out over {cv.n_days} days ({len(cv.folds)} folds): RMSE {cv.mean_rmse_c:.3f} K "
        f"(sigma {cv.sd_rmse_c:.3f} K); persistence baseline {cv.persistence_mean_rmse_c:.3f} K. See report.md.",
        "Anchor: " + (", ".join(f"{k} = {v:g}" for k, v in f.spec.fixed.items()) or "none")
        + " (from temperatures alone only ratios are identifiable).",
        "q_oc_kw + q_ap_kw = the fitted load Q, split equally (paper Table 2 ratio)"
        + ("; fitted as an always-on load (no occupancy column) - the plant applies it only while occupied."
           if not d.has_occupancy else "."),
    ]
    files: dict[str, Path] = {}
    text = building_toml_text(f, name=building_name, room_id=room_id, header=header, two_region=inp.two_region)
    files["building TOML (thermalsim.building.load_building)"] = write_building_toml(
        out_dir / "calibrated-building.toml", text)
    prow = parameter_rows(f, f.spec.region)
    if inp.two_region is not None:
        prow += parameter_rows(inp.two_region, "two")
    files["fitted parameters with standard errors"] = write_csv(out_dir / "parameters.csv", prow)
    files["per-fold RMSE and parameters"] = write_csv(out_dir / "folds.csv", fold_rows(cv))
    summary = {"source": d.source, "mapping": inp.mapping_source, "days": list(d.day_labels),
               "dropped": [{"day": a, "reason": b} for a, b in d.dropped], "cv": cv.summary(),
               "alternatives": {a.label: a.cv.summary() for a in inp.alternatives},
               "fit": {"rmse_c": f.rmse_c, "one_step_rmse_c": f.one_step_rmse_c,
                       "parameters": {e.name: {"value": e.value, "se": e.se, "unit": e.unit, "status": e.status,
                                               "boot_low": e.boot_low, "boot_high": e.boot_high} for e in f.estimates}},
               "paper": {"rmse_c": PAPER_RMSE_C, "sd_c": PAPER_RMSE_SD_C}}
    if inp.two_region is not None:
        summary["two_region"] = {e.name: {"value": e.value, "se": e.se, "status": e.status}
                                 for e in inp.two_region.estimates}
    p = out_dir / "summary.json"
    outputs.write_text(p, json.dumps(_finite(summary), indent=2, allow_nan=False))
    files["machine-readable summary"] = p
    title = (f"{Path(d.source).name}: leave-{cv.p}-out validation, RMSE {cv.mean_rmse_c:.2f} K "
             f"(σ {cv.sd_rmse_c:.2f}), persistence {cv.persistence_mean_rmse_c:.2f} K\n{inp.heating_description}")
    files["predicted vs measured plot"] = plot_validation(out_dir / "validation.png", d, cv, title)
    files["this report"] = out_dir / "report.md"
    md = markdown_report(inp, {k: v.name for k, v in files.items()})
    outputs.write_text(files["this report"], md)   # last: its presence means the set is complete
    log.info("wrote %s", ", ".join(str(v) for v in files.values()))
    return files


def _finite(o: object) -> object:
    """JSON-safe copy: NaN -> null, inf -> 'inf'."""
    if isinstance(o, float):
        return None if math.isnan(o) else ("inf" if math.isinf(o) else o)
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, (np.floating, np.integer)):
        return _finite(o.item())
    return o
