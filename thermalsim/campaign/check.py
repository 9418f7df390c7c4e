"""``thermalsim sweep --dry-run``: the plan, and whether the inputs cover every run.

Weather: every simulated date (warm-up days included) is checked against the weather file by
building the weather service's core, which refuses hours it cannot cover. Occupancy: the pool
is built once and the actual/erroneous assignment of every simulated (seed, level, pattern) is
drawn exactly as the occupancy service draws it, so a level without enough candidates is
reported before anything runs.
"""
from __future__ import annotations

from typing import Any

from thermalsim.campaign.plan import Campaign, RunSpec


def coverage_problems(c: Campaign, specs: list[RunSpec], progress: Any = None) -> list[str]:
    """Human-readable problems (empty if every run is covered)."""
    from thermalsim.occupancy.injector import build_assignment, eligible_actuals
    from thermalsim.runtime.plan import make_core
    from thermalsim.scenario import scenario_from_text
    from thermalsim.services.occupancy.core import PAPER_ERROR_LEVELS_PCT, scenario_pool

    problems: list[str] = []
    seen_dates: set[Any] = set()
    pools: dict[tuple[str, int], Any] = {}
    eligible: dict[tuple[str, int, float], Any] = {}
    seen_occ: set[tuple[Any, ...]] = set()
    for spec in specs:
        sc = scenario_from_text(c.scenario_text(spec), "<campaign>")
        if spec.date not in seen_dates:
            seen_dates.add(spec.date)
            try:
                make_core("weather", sc, sc.run_id)
            except (ValueError, LookupError, OSError) as exc:
                problems.append(f"{spec.date} (weather {sc.weather_source}): {exc}")
        occ_key = (sc.occupancy_source, sc.seed, sc.occupancy_error_pct, sc.occupancy_pattern, sc.days + sc.warmup_days,
                   sc.occupancy_tolerance_pct, sc.occupancy_actuals)
        if occ_key in seen_occ:
            continue
        seen_occ.add(occ_key)
        try:
            pk = (sc.occupancy_source, sc.occupancy_pool_generated)
            if pk not in pools:
                pools[pk] = scenario_pool(sc)
            pool = pools[pk]
            actual = None
            if sc.occupancy_actuals == "eligible":
                ek = (*pk, sc.occupancy_tolerance_pct)
                if ek not in eligible:
                    eligible[ek] = eligible_actuals(pool, error_levels_pct=PAPER_ERROR_LEVELS_PCT, n_patterns=15,
                                                    tolerance_pct=sc.occupancy_tolerance_pct)
                actual = eligible[ek]
                if len(actual) == 0:
                    raise LookupError("no real string has 15 candidates at every level within "
                                      f"±{sc.occupancy_tolerance_pct} pp")
            build_assignment(pool, list(sc.rooms), sc.days + sc.warmup_days, sc.occupancy_error_pct,
                             sc.occupancy_pattern, sc.seed, tolerance_pct=sc.occupancy_tolerance_pct,
                             actual_indices=actual)
        except (ValueError, LookupError, OSError) as exc:
            problems.append(f"{spec.key} (occupancy {sc.occupancy_source}, {sc.occupancy_error_pct:g} %, "
                            f"pattern {sc.occupancy_pattern}): {exc}")
        if progress is not None:
            progress.update(1)
    return problems
