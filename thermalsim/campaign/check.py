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
    import json
    import tomllib

    from thermalsim.cache import cache_dir
    from thermalsim.occupancy.setup import scenario_assignment, scenario_pool
    from thermalsim.runtime.plan import make_core
    from thermalsim.scenario import scenario_from_text

    problems: list[str] = []
    seen_dates: set[Any] = set()
    pools: dict[str, Any] = {}
    seen_occ: set[tuple[Any, ...]] = set()
    for spec in specs:
        text = c.scenario_text(spec)
        sc = scenario_from_text(text, "<campaign>")
        if spec.date not in seen_dates:
            seen_dates.add(spec.date)
            try:
                make_core("weather", sc, sc.run_id)
            except (ValueError, LookupError, OSError) as exc:
                problems.append(f"{spec.date} (weather {sc.weather_source}): {exc}")
        occ_key = (sc.seed, sc.occupancy_error_pct, sc.occupancy_pattern, sc.days + sc.warmup_days)
        occ_table = {k: v for k, v in tomllib.loads(text).get("occupancy", {}).items() if k not in ("error_pct",
                                                                                                  "pattern")}
        pool_key = json.dumps(occ_table, sort_keys=True, default=str)
        if (pool_key, *occ_key) in seen_occ:
            continue
        seen_occ.add((pool_key, *occ_key))
        try:
            if pool_key not in pools:
                pools[pool_key] = scenario_pool(sc, cache_dir=cache_dir())   # the occupancy service's own pool
            scenario_assignment(sc, pools[pool_key])                        # ... and its own draw
        except (ValueError, LookupError, OSError) as exc:
            problems.append(f"{spec.key} (occupancy {sc.occupancy_source}, {sc.occupancy_error_pct:g} %, "
                            f"pattern {sc.occupancy_pattern}): {exc}")
        if progress is not None:
            progress.update(1)
    return problems
