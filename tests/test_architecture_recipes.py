"""docs/architecture.md's three recipes, each followed as written - two files' worth of change -
and run: a controller (a module + a registry row), a service (a module + a services-table row),
a KPI (a registry row; its definition in docs/kpis.md is prose). Each module is written here
into a temporary folder, as a user would write the file; the row is the one addition to the
table, made the way the file's own literal would make it."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from thermalsim.protocols import RoomStates, decode
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.runtime.plan import bundled_table_path
from thermalsim.scenario import load_scenario

CONTROLLER_MODULE = '''
"""Recipe 1, file 1: a controller that holds one fixed command all day."""
import numpy as np

from thermalsim.control.base import ControllerContext, Decision, Observation


class ConstantController:
    name = "constant"

    def __init__(self, ctx: ControllerContext):
        self.n_rooms = len(ctx.building.room_ids)
        self.supply_temp_c = float(ctx.options.get("supply_temp_c", 24.0))     # [degC]

    def decide(self, obs: Observation) -> Decision:
        return Decision(supply_temp_c=self.supply_temp_c, recirc_fraction=0.8,
                        room_flow_m3_s=np.full(self.n_rooms, 0.05))
'''

SERVICE_MODULE = '''
"""Recipe 2, file 1: a sensor service - the room temperatures as a 0.1-K-resolution sensor
would report them, on a topic of its own."""
from thermalsim.protocols import RoomStates
from thermalsim.runtime.core import Outbound, ServiceContext, ServiceCore, TickInputs
from thermalsim.runtime.declare import EVERY_TICK, Input, Output, ServiceSpec, service_spec

RESOLUTION_K = 0.1


def quantised(values):
    return tuple(round(v / RESOLUTION_K) * RESOLUTION_K for v in values)


class RoundingSensorCore(ServiceCore):
    @classmethod
    def declare(cls, ctx: ServiceContext) -> ServiceSpec:
        return service_spec(ctx.name, "sensor", description="room temperatures at 0.1 K resolution", inputs=(
            Input("plant/rooms", RoomStates, EVERY_TICK, description="the plant's readings at t_k"),
        ), outputs=(
            Output("sensors/rooms", RoomStates, EVERY_TICK, phase="step", description="the readings, quantised"),
        ))

    def step(self, tick: int, inputs: TickInputs) -> list[Outbound]:
        rooms = inputs.get("plant/rooms")
        return [("sensors/rooms", RoomStates(**self.header(tick), room_ids=rooms.room_ids,
                                             t_oc_c=quantised(rooms.t_oc_c), t_un_c=quantised(rooms.t_un_c),
                                             t_return_c=rooms.t_return_c))]
'''


@pytest.fixture
def user_module_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder of the user's modules, importable here and in the service processes."""
    import os

    folder = tmp_path / "user"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")]))
    return folder


def _with_services_table(scenario: Path, table: Path) -> Path:
    scenario.write_text(scenario.read_text() + f'\n[services]\ntable = "{table}"\n')
    return scenario


def test_a_controller_is_a_module_and_a_registry_row(make_scenario, user_module_dir, monkeypatch) -> None:
    from thermalsim.control import registry

    (user_module_dir / "constant_controller.py").write_text(CONTROLLER_MODULE)
    # file 2: the row of SPECS in thermalsim/control/registry.py, as its literal would declare it

    def factory(ctx):
        from constant_controller import ConstantController
        return ConstantController(ctx)

    monkeypatch.setitem(registry.SPECS, "constant", registry.ControllerSpec(
        "constant", "one fixed command all day", factory, frozenset({"tick", "sim_time_s", "local_time", "previous"}),
        options={"supply_temp_c": "the supply temperature [degC]"}))
    path = make_scenario("recipe-ctrl", hours=2.0, controller="constant")
    path.write_text(path.read_text() + "\n[controller.options]\nsupply_temp_c = 26.0\n")
    sc = load_scenario(path)                                   # the scenario names it: kind = "constant"
    run = load_run(run_inprocess(sc, path.parent / "ctrl.mcap", progress=False))
    assert run.complete and run.n_ticks == 240
    delay = sc.command_delay_ticks
    assert (run.supply_temp_c[delay:] == 26.0).all()           # the plant applied this controller's command
    assert (run.heating_kw[delay:] > 0).any()


def test_a_service_is_a_module_and_a_table_row(make_scenario, user_module_dir, tmp_path) -> None:
    """Both modes run the new service with no runtime change; its topic is recorded, quantised,
    and the two recordings are byte-identical."""
    from thermalsim.deploy.launch import Launcher

    (user_module_dir / "rounding_sensor.py").write_text(SERVICE_MODULE)
    table = tmp_path / "services.toml"                         # file 2: one row added to the default table
    table.write_text(bundled_table_path("default").read_text() + textwrap.dedent('''
        [[services]]
        name = "sensor"
        core = "rounding_sensor:RoundingSensorCore"
        '''))
    path = _with_services_table(make_scenario("recipe-svc", hours=1.0, controller="schedule-original"), table)
    sc = load_scenario(path)
    one = run_inprocess(sc, tmp_path / "inproc" / "run.mcap", progress=False)
    messages, _meta, finished = read_recording(one)
    assert finished
    sensed = [decode(m.data, RoomStates) for m in messages if m.topic.endswith("/sensors/rooms")]
    plant = {r.tick: r for r in (decode(m.data, RoomStates) for m in messages if m.topic.endswith("/plant/rooms"))}
    assert [r.tick for r in sensed] == list(range(120))
    for r in sensed:
        assert r.source == "sensor"
        np.testing.assert_allclose(r.t_oc_c, plant[r.tick].t_oc_c, atol=0.05 + 1e-9)
        assert all(abs(v / 0.1 - round(v / 0.1)) < 1e-6 for v in r.t_oc_c)
    res = Launcher(sc, str(path), tmp_path / "multi", progress=False).run()
    assert res.exit_code == 0, res.message
    assert res.mcap_path is not None and res.mcap_path.read_bytes() == one.read_bytes()


def test_a_kpi_is_a_registry_row(make_scenario, monkeypatch, tmp_path) -> None:
    """One KpiSpec row from the existing sums: every report computes it, with its unit."""
    from thermalsim.metrics import registry
    from thermalsim.metrics.kpis import compute_kpis, kpi_unit

    row = registry.KpiSpec("ener_ahu_kwh", "kWh", "energy of the AHU alone: coils and supply fan", "Eq. 10 [1]",
                           lambda s, c: (s.heating + s.cooling + s.fan) * c.tick_h, per_day=True)
    monkeypatch.setattr(registry, "RUN_KPIS", registry.RUN_KPIS + (row,))     # the row in thermalsim/metrics/registry.py
    run = load_run(run_inprocess(load_scenario(make_scenario("recipe-kpi", hours=2.0, controller="schedule-original")),
                                 tmp_path / "kpi.mcap", progress=False))
    kpis = compute_kpis(run)
    want = kpis["ener_heat_kwh"] + kpis["ener_cool_kwh"] + kpis["ener_fan_kwh"]
    assert kpis["ener_ahu_kwh"] == pytest.approx(want, rel=1e-12) and want > 0
    assert kpis["ener_ahu_kwh"] + kpis["ener_spot_kwh"] == pytest.approx(kpis["ener_tot_kwh"], rel=1e-12)
    assert kpi_unit("ener_ahu_kwh") == "kWh" and registry.kpi_spec("ener_ahu_kwh") is row
    assert "`ener_ahu_kwh` | kWh" in registry.kpi_table_markdown()
