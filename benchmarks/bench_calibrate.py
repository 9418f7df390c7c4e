"""Calibration benchmark: cross-validated RMSE of several input mappings on the bundled example.

    python benchmarks/bench_calibrate.py [--folds 30] [--seed 0] [--primary-folds 200]

Prints a Markdown table (the one in docs/calibration.md): leave-5-out fold RMSE mean/sigma,
per-day RMSE, the persistence baseline and the wall time of each configuration, all on the
same seeded folds. Configurations:

* water-delta-t (Aqara / Shelly pair), solar off / on   - the brief's proxy, H = g max(T_s - T_r, 0)
* drive-temperature = mean water temperature            - linearised radiator law, H = g (T_w - T)
* drive-temperature = thermostat set point              - DIAGNOSTIC only: a closed-loop model
  (the heating follows the controller's set point), not a plant model
* none                                                  - envelope and constant load only
"""
from __future__ import annotations

import argparse
import dataclasses
import time

from thermalsim.calibrate import ModelSpec, cross_validate, example_mapping, fit, load_series
from thermalsim.calibrate.mapping import CsvMapping, HeatingMapping


def configurations(base: CsvMapping) -> list[tuple[str, CsvMapping]]:
    dt = lambda a, b: HeatingMapping("water-delta-t", (a, b), "degC")  # noqa: E731
    return [
        ("water-delta-t Aqara (default)", base.with_solar(False)),
        ("water-delta-t Aqara + solar", base.with_solar(True)),
        ("water-delta-t Shelly", dataclasses.replace(base.with_solar(False), heating=dt("Shelly_supply", "Shelly_return"))),
        ("drive = mean water temperature (Aqara)", dataclasses.replace(
            base.with_solar(False), heating=HeatingMapping("drive-temperature", ("Aqara_supply", "Aqara_return"), "degC"))),
        ("drive = mean water temperature + solar", dataclasses.replace(
            base.with_solar(True), heating=HeatingMapping("drive-temperature", ("Aqara_supply", "Aqara_return"), "degC"))),
        ("drive = set point (diagnostic, closed loop)", dataclasses.replace(
            base.with_solar(False), heating=HeatingMapping("drive-temperature", ("Setpoint",), "degC"))),
        ("no heating input", dataclasses.replace(base.with_solar(False), heating=HeatingMapping("none", (), "-"))),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folds", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--primary-folds", type=int, default=0, help="also run the default mapping on this many folds")
    a = ap.parse_args()
    print("| configuration | fold RMSE mean [K] | σ [K] | day RMSE mean [K] | σ [K] | persistence [K] | "
          "skill | fitted (all days) | wall [s] |")
    print("|---|---:|---:|---:|---:|---:|---:|---|---:|")
    rows = configurations(example_mapping())
    if a.primary_folds:
        rows.append((f"water-delta-t Aqara, {a.primary_folds} folds", rows[0][1]))
    for i, (label, m) in enumerate(rows):
        folds = a.primary_folds if (a.primary_folds and i == len(rows) - 1) else a.folds
        data = load_series(m, min_days=6)
        spec = ModelSpec.for_data(data)
        t0 = time.perf_counter()
        cv = cross_validate(data, spec, p=5, n_folds=folds, seed=a.seed)
        wall = time.perf_counter() - t0
        f = fit(data, spec, uncertainty=False)
        params = ", ".join(f"{e.name}={e.value:.3g}" for e in f.estimates if not e.fixed)
        print(f"| {label} | {cv.mean_rmse_c:.3f} | {cv.sd_rmse_c:.3f} | {cv.day_mean_rmse_c:.3f} | "
              f"{cv.day_sd_rmse_c:.3f} | {cv.persistence_mean_rmse_c:.3f} | {100 * cv.skill:+.0f} % | {params} | "
              f"{wall:.1f} |", flush=True)


if __name__ == "__main__":
    main()
