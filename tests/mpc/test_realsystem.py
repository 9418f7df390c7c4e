"""NS and SA through the REAL system (in-process runtime: the same services and messages as the
multi-process run, real SPOT agents acting on the actual 30-s occupancy), perfect prediction,
one full day in winter and in summer. Slow: about 1-2 min per run on this machine."""
from __future__ import annotations

import numpy as np
import pytest

SEASONS = {"winter": ("2016-01-15", "kitchener-waterloo-2016-01"), "summer": ("2016-07-15", "chicago-ohare-tmy3")}


def run_day(kind: str, season: str, tmp_path, options: str = "") -> dict:
    from thermalsim.metrics.kpis import compute_kpis
    from thermalsim.recording.reader import load_run
    from thermalsim.runtime.inprocess import run_inprocess
    from thermalsim.scenario import scenario_from_text

    date, source = SEASONS[season]
    spot = kind == "mpc-sa"
    text = (f'[run]\nname = "mpc-test-{kind}-{season}"\nstart_date = {date}\nseason = "{season}"\n'
            f'[weather]\nsource = "{source}"\n[occupancy]\nsource = "bundled"\n'
            f'[controller]\nkind = "{kind}"\n[controller.options]\n{options}\n'
            f'[spot]\nenabled = {"true" if spot else "false"}\n')
    out = tmp_path / f"{kind}-{season}.mcap"
    run_inprocess(scenario_from_text(text), out, progress=False)
    run = load_run(out)
    k = compute_kpis(run)
    statuses = [s for _, s, _ in run.controller_status]
    return {"energy": k["ener_tot_kwh"], "disc": k["disc_pct_pooled"], "disc_tol": k["disc_pct_pooled_tol001"],
            "fallbacks": sum(s != "ok" for s in statuses), "n": len(statuses), "run": run}


@pytest.mark.slow
@pytest.mark.parametrize("season", ["winter", "summer"])
def test_real_system_day(season: str, tmp_path) -> None:
    ns = run_day("mpc-ns", season, tmp_path)
    sa = run_day("mpc-sa", season, tmp_path)
    for r in (ns, sa):
        run = r["run"]
        assert r["n"] == 144 and r["fallbacks"] == 0
        assert r["disc_tol"] <= 0.5, r["disc_tol"]
        # equipment limits in the recording
        assert np.all((run.supply_temp_c >= 12 - 1e-9) & (run.supply_temp_c <= 35 + 1e-9))
        assert np.all((run.recirc_fraction >= -1e-9) & (run.recirc_fraction <= 0.8 + 1e-9))
        assert np.all(run.room_flow_m3_s >= -1e-12) and np.all(run.room_flow_m3_s.sum(axis=1) <= 4 + 1e-9)
    assert sa["energy"] <= ns["energy"] * 1.001
