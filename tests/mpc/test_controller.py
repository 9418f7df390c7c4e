"""The MPC controllers through the real services (in-process runtime), the published command
inside its bounds, and the wall-clock safety net recorded when it fires."""
from __future__ import annotations

import re

import msgpack
import numpy as np
import pytest

from thermalsim.control.base import Decision
from thermalsim.control.mpc.controller import project_first_step
from thermalsim.control.mpc.problem import Plan
from thermalsim.metrics.kpis import compute_kpis
from thermalsim.protocols import AhuCommand, decode, encode
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario, scenario_from_text
from thermalsim.services.controller.core import ControllerCore

from mpc_harness import load_instance

NOTE = re.compile(r"^scp \d+ it, \d+ LP \(\d+ certified\), \d+ simplex it")


def _messages(path, suffix):
    return [msgpack.unpackb(m.data) for m in read_recording(path)[0] if m.topic.endswith(suffix)]


def _with_options(path, options: str):
    text = path.read_text().replace('[spot]', f'[controller.options]\n{options}\n[spot]')
    return scenario_from_text(text, path)


def test_mpc_run_holds_u_within_the_hour_and_keeps_timings_out_of_the_command(make_scenario, tmp_path) -> None:
    path = make_scenario("mpc-ns-short", season="winter", hours=2.0, controller="mpc-ns", spot=False)
    out = run_inprocess(load_scenario(path), tmp_path / "run.mcap", progress=False)
    cmds = _messages(out, "/control/ahu")
    diags = _messages(out, "/diag/controller")
    assert len(cmds) == len(diags) == 12                       # one decision every 10 min, each timed
    for c in cmds:
        assert c["status"] == "ok" and NOTE.match(c["note"]) and " ms" not in c["note"], c["note"]
        assert 12.0 <= c["supply_temp_c"] <= 35.0 and 0.0 <= c["recirc_fraction"] <= 0.8
        assert min(c["room_flow_m3_s"]) >= 0.0 and sum(c["room_flow_m3_s"]) <= 4.0
    us = [c["supply_temp_c"] for c in cmds]
    assert us[0:6] == [us[0]] * 6 and us[6:12] == [us[6]] * 6   # u changes only on the hour (paper §3.3)
    assert all(d["cpu_ms"] > 0.0 and d["wall_ms"] > 0.0 and d["detail"].startswith("mpc-ns decision") for d in diags)
    # the LPs not solved, split on the diagnostics topic; the note's "(N certified)" counts both kinds
    for c, d in zip(cmds, diags):
        split = re.search(r"LPs not solved: (\d+) polish skipped, (\d+) certified", d["detail"])
        assert split, d["detail"]
        assert int(split.group(1)) + int(split.group(2)) == int(re.search(r"\((\d+) certified\)", c["note"]).group(1))


def test_wall_clock_safety_net_is_recorded_in_the_status_and_flagged_in_the_metrics(make_scenario, tmp_path) -> None:
    path = make_scenario("mpc-guard", season="summer", hours=1.0, controller="mpc-sa", spot=True)
    sc = _with_options(path, "time_budget_s = 0.0")
    out = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    run = load_run(out)
    statuses = [s for _, s, _ in run.controller_status]
    assert statuses == ["wallclock-guard"] * 6
    assert all("wall-clock safety net" in c["note"] for c in _messages(out, "/control/ahu"))
    assert compute_kpis(run)["ctrl_wallclock_guard_n"] == 6.0
    # the commands are still valid plans (the start iterate, projected onto the bounds)
    assert np.all(run.room_flow_m3_s >= 0.0) and np.all((run.supply_temp_c >= 12.0) & (run.supply_temp_c <= 35.0))


def test_first_step_is_projected_onto_its_bounds_and_real_moves_are_counted() -> None:
    """Regression: plan.heater_duty[:, 0] = 1.0000000000000224 stopped a run at the schema's maximum 1.0."""
    pb, warm = load_instance("winter-sa-1200-midday")
    h = pb.horizon
    heater = np.zeros((pb.n_rooms, h))
    heater[:, 0] = [1.0000000000000224, 1.2, -1e-17, 0.5, 1.0]
    flows = np.full((1, h), 0.3)
    flows[0, 0] = 4.0 + 1e-12                                    # the zone maximum, by rounding
    plan = Plan(flows, np.full(h, 24.0), heater, recirc=np.r_[0.8000000000001, np.full(h - 1, 0.5)],
                fan_effect_pmv=np.zeros((pb.n_rooms, h)))
    first = project_first_step(pb, plan, spot_aware=True)
    assert first.heater_duty.max() == 1.0 and first.heater_duty.min() == 0.0
    assert first.recirc_fraction == pb.recirc_max
    assert first.room_flow_m3_s.sum() <= pb.zone_max_flow_m3_s[0] and first.room_flow_m3_s.min() >= 0.0
    assert first.n_projected == 1 and "planned_heater_duty[1] 1.2->1.0" in first.projected[0]   # only > 1e-9


def test_published_command_is_projected_onto_the_schema_bounds(make_scenario) -> None:
    """Whatever a controller returns, the service encodes a valid AhuCommand (no rc 2 on rounding)."""
    core = ControllerCore.for_scenario(load_scenario(make_scenario("proj", controller="schedule")), "proj-run")
    n = len(core.rooms)
    decision = Decision(supply_temp_c=60.00000000001, recirc_fraction=1.0000000000000002,
                        room_flow_m3_s=np.r_[-1e-17, 20.5, np.full(n - 2, 0.2)], status="ok", comfort_slack_k=-1e-18,
                        planned_heater_duty=np.r_[1.0000000000000224, np.zeros(n - 1)],
                        planned_fan_effect_pmv=np.r_[1.3, np.zeros(n - 1)], note="test")
    cmd = core._command(7, decision)
    assert decode(encode(cmd), AhuCommand) == cmd                # the codec's schema check passes
    assert cmd.supply_temp_c == 60.0 and cmd.recirc_fraction == 1.0 and cmd.room_flow_m3_s[:2] == (0.0, 20.0)
    assert cmd.planned_heater_duty[0] == 1.0 and cmd.planned_fan_effect_pmv[0] == 1.0
    assert "2 value(s) projected onto the schema bounds" in cmd.note       # 20.5 -> 20 and 1.3 -> 1
    with pytest.raises(Exception):                              # the unprojected value is what failed before
        encode(AhuCommand(**{**cmd.__dict__, "planned_heater_duty": (1.0000000000000224,) + cmd.planned_heater_duty[1:]}))


@pytest.mark.parametrize("line,field", [('scp_solver = "fast"', "scp_solver"), ("scp_max_lps = 0", "scp_max_lps"),
                                        ('time_budget_s = "soon"', "time_budget_s"),
                                        ("lp_row_margin_k = -1.0", "lp_row_margin_k"),
                                        ('lp_row_margin_k = "some"', "lp_row_margin_k"),
                                        ('scp_stop_on_reject = "yes"', "scp_stop_on_reject"),
                                        ("scp_skip_feasible_polish = 1", "scp_skip_feasible_polish"),
                                        ("scp_block_after_steps = 1.5", "scp_block_after_steps"),
                                        ("scp_tol_rel = -1e-5", "scp_tol_rel"),
                                        ("scp_reject_stop_factor = -1.0", "scp_reject_stop_factor"),
                                        ('lp_carried_tr_simplex = "primal"', "lp_carried_tr_simplex")])
def test_a_bad_mpc_option_value_names_the_file_and_field(make_scenario, line: str, field: str) -> None:
    from thermalsim.building import ConfigError
    path = make_scenario("badopt", controller="mpc-ns", spot=False)
    with pytest.raises(ConfigError, match=f"controller.options.{field}"):
        _with_options(path, line)


def test_the_previous_solver_stays_selectable(make_scenario, tmp_path) -> None:
    path = make_scenario("mpc-legacy", season="winter", hours=1.0, controller="mpc-ns", spot=False)
    out = run_inprocess(_with_options(path, 'scp_solver = "legacy"'), tmp_path / "run.mcap", progress=False)
    cmds = _messages(out, "/control/ahu")
    assert len(cmds) == 6 and all(c["status"] == "ok" and c["note"].startswith("legacy scp") for c in cmds)


def test_rows_by_need_is_an_option_of_a_run(make_scenario, tmp_path) -> None:
    """lp_row_margin_k reaches the solver, and a run with it gives valid commands (the LP optimum is
    the full LP's; docs/mpc.md §3)."""
    path = make_scenario("mpc-rows", season="summer", hours=1.0, controller="mpc-sa", spot=True)
    sc = _with_options(path, "lp_row_margin_k = 3.0")
    out = run_inprocess(sc, tmp_path / "run.mcap", progress=False)
    cmds = _messages(out, "/control/ahu")
    assert len(cmds) == 6 and all(c["status"] == "ok" and NOTE.match(c["note"]) for c in cmds)
    from types import SimpleNamespace

    from thermalsim.control.mpc.controller import MpcController
    ctrl = MpcController(SimpleNamespace(options={"lp_row_margin_k": 3.0}), spot_aware=True)   # reads only the options
    assert ctrl._scp_options.lp_row_margin_k == 3.0
    assert MpcController(SimpleNamespace(options={}), spot_aware=True)._scp_options.lp_row_margin_k is None   # by size
    auto = MpcController(SimpleNamespace(options={"lp_row_margin_k": "auto"}), spot_aware=True)._scp_options
    assert auto.lp_row_margin_k is None


def test_rows_by_need_by_size() -> None:
    """The default ('auto') hands HiGHS every row below 10 rooms (the 5-room path is unchanged) and uses
    rows by need at 1 K from 10 rooms on; an explicit margin applies at every size (docs/mpc.md §5.10)."""
    from mpc_harness import load_instance, tiled

    from thermalsim.control.mpc.scp import ScpOptions, ScpSolver, row_margin_for
    auto = ScpOptions()
    assert [row_margin_for(auto, n) for n in (5, 9, 10, 20, 50)] == [0.0, 0.0, 1.0, 1.0, 1.0]
    assert [row_margin_for(ScpOptions(lp_row_margin_k=m), n) for m, n in ((3.0, 5), (0.0, 50))] == [3.0, 0.0]
    pb, _ = load_instance("winter-ns-1200-midday")
    assert ScpSolver(pb).row_margin_k == 0.0 and ScpSolver(tiled(pb, 20)).row_margin_k == 1.0
    from thermalsim.control.mpc.options import mpc_option_error
    assert [mpc_option_error("lp_row_margin_k", v) is None for v in ("auto", 0, 1.0, "1", True, -0.5)] == \
        [True, True, True, False, False, False]
