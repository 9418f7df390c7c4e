"""Declared services: the services table, the connection-graph check at start-up, a service
replaced by another implementing the same declaration, and the causality table in the docs
generated from the declarations."""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest

from thermalsim.building import ConfigError
from thermalsim.protocols import AhuCommand, ErrorReport, RoomStates, SpotCommand
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.declare import EVERY_TICK, Every, Input, Output, service_spec
from thermalsim.runtime.graph import GraphError, resolve
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.runtime.plan import build_plan, bundled_table_path
from thermalsim.scenario import load_scenario

STUBS = Path(__file__).parent / "stubs"
DOCS = Path(__file__).parent.parent / "docs"


def _table_with(tmp_path: Path, replace: dict[str, str]) -> Path:
    """The default services table with some rows' cores replaced."""
    text = bundled_table_path("default").read_text()
    for name, core in replace.items():
        pattern = rf'(name = "{re.escape(name)}"\ncore = )"[^"]+"'
        text, n = re.subn(pattern, rf'\1"{core}"', text)
        assert n == 1, name
    p = tmp_path / "services.toml"
    p.write_text(text)
    return p


def _with_table(scenario: Path, table: Path) -> Path:
    scenario.write_text(scenario.read_text() + f'\n[services]\ntable = "{table}"\n')
    return scenario


def test_default_table_expands_per_room_and_derives_everything(make_scenario):
    sc = load_scenario(make_scenario("plan", hours=1.0, controller="reactive", spot=True))
    plan = build_plan(sc)
    assert plan.names == ("weather", "occupancy", "plant", "controller", "spot-room1", "spot-room2", "spot-room3",
                          "spot-room4", "spot-room5", "logger")
    g = plan.graph
    assert g.owner_of("spot/room3/command") == "spot-room3" and g.owner_of("plant/rooms") == "plant"
    # readiness from the declaration: the plant needs the controller only at decision ticks
    plant = g.spec("plant")
    assert ("control/ahu", 0) in plant.required_at(0) and ("control/ahu", 0) not in plant.required_at(1)
    assert ("spot/room1/command", 0) in plant.required_at(1)
    # the logger expects every scheduled recorded output, nothing of the control plane
    logger = g.spec("logger")
    expected = {t for t, _lag in logger.required_at(0)}
    assert {"plant/rooms", "plant/state", "plant/ahu", "control/ahu", "occupancy/day-plan",
            "spot/room5/command"} <= expected
    assert not any(t.startswith(("svc/", "clock/", "diag/")) for t in expected)
    assert {t for t, _ in logger.required_at(1)} == expected - {"control/ahu", "weather/forecast",
                                                                "occupancy/forecast", "occupancy/day-plan"}
    # subscriptions from the declaration: SPOT reads only its two inputs
    assert g.spec("spot-room2").subscriptions() == ("occupancy/actual", "plant/rooms")
    # access table: each service publishes only its own keys
    acl = g.access_table("thermalsim/r")
    assert acl["spot-room2"]["publish"][0] == "thermalsim/r/spot/room2/command"
    assert not any("plant/" in k for k in acl["spot-room2"]["publish"])
    assert "thermalsim/r/clock/grant" in acl["coordinator"]["publish"]
    # without SPOT there are no SPOT rows and the plant needs no SPOT input
    plan_ns = build_plan(load_scenario(make_scenario("plan-ns", hours=1.0, spot=False)))
    assert not any(n.startswith("spot-") for n in plan_ns.names)
    assert not any(t.startswith("spot/") for t, _ in plan_ns.spec("plant").required_at(1))


def test_controller_reads_what_its_controller_consumes(make_scenario):
    sched = build_plan(load_scenario(make_scenario("c-s", hours=1.0, controller="schedule"))).spec("controller")
    assert {i.topic for i in sched.inputs} == {"plant/rooms"}
    mpc = build_plan(load_scenario(make_scenario("c-m", hours=1.0, controller="mpc-sa"))).spec("controller")
    topics = {(i.topic, i.lag_ticks) for i in mpc.inputs}
    assert {("occupancy/forecast", 0), ("weather/forecast", 0), ("occupancy/actual", 1),
            ("spot/room1/command", 1)} <= topics
    assert ("plant/state", 0) not in topics            # the MPC estimates its state from measurements


def _spec(name, inputs=(), outputs=()):
    return service_spec(name, name, inputs=tuple(inputs), outputs=tuple(outputs))


def test_graph_check_names_the_problem():
    rooms = Output("plant/rooms", RoomStates, EVERY_TICK, phase="release")
    cmd = Output("control/ahu", AhuCommand, Every(20))
    with pytest.raises(GraphError, match="needs 'control/ahu'.*no service of this run publishes it"):
        resolve([_spec("plant", [Input("control/ahu", AhuCommand, Every(20))], [rooms])])
    with pytest.raises(GraphError, match="declared as an output by both 'a' and 'b'"):
        resolve([_spec("a", outputs=[rooms]), _spec("b", outputs=[rooms])])
    with pytest.raises(GraphError, match="expects thermalsim.SpotCommand on 'plant/rooms'"):
        resolve([_spec("a", outputs=[rooms]), _spec("b", [Input("plant/rooms", SpotCommand)])])
    with pytest.raises(GraphError, match="needs 'control/ahu' at tick 1 .* every 10 min"):
        resolve([_spec("c", outputs=[cmd]), _spec("p", [Input("control/ahu", AhuCommand, EVERY_TICK)])])
    with pytest.raises(GraphError, match="event topic"):
        resolve([_spec("c"), _spec("p", [Input("svc/c/error", ErrorReport)])])
    # plant <-> spot in the same tick is a cycle unless the plant's state is a release output
    step_rooms = Output("plant/rooms", RoomStates, EVERY_TICK, phase="step")
    spot_out = Output("spot/r/command", SpotCommand, EVERY_TICK)
    spot = _spec("spot-r", [Input("plant/rooms", RoomStates)], [spot_out])
    with pytest.raises(GraphError, match="unbroken same-tick cycle: .*plant.step -> spot-r.step -> plant.step"):
        resolve([_spec("plant", [Input("spot/r/command", SpotCommand)], [step_rooms]), spot])
    resolve([_spec("plant", [Input("spot/r/command", SpotCommand)], [rooms]), spot])                 # release: fine
    resolve([_spec("plant", [Input("spot/r/command", SpotCommand, lag_ticks=1)], [step_rooms]), spot])  # lag: fine
    # the rate of a lagged input is checked at the producer's tick
    with pytest.raises(GraphError, match="at tick 20 \\(message of tick 19\\)"):
        resolve([_spec("c", outputs=[cmd]), _spec("p", [Input("control/ahu", AhuCommand, Every(20), lag_ticks=1)])])


def test_blame_follows_the_missing_inputs_to_their_owner(make_scenario):
    g = build_plan(load_scenario(make_scenario("blame", hours=1.0, controller="reactive"))).graph
    waiting = {"logger": ("spot/room3/command", "plant/ahu"), "plant": ("spot/room3/command",)}
    assert g.blame(waiting) == "spot-room3"                 # spot-room3 waits for nothing: it is stuck
    assert g.blame({"spot-room1": ("plant/rooms",), "plant": ("spot/room1/command",)}) is None   # a loop
    assert g.blame({}) is None


def test_bad_services_table_is_a_clear_config_error(make_scenario, tmp_path):
    table = tmp_path / "t.toml"
    table.write_text('[[services]]\nname = "plant"\ncore = "thermalsim.services.plant.core:PlantCore"\n')
    sc = load_scenario(_with_table(make_scenario("bad", hours=1.0), table))
    with pytest.raises(ConfigError, match=r"t.toml: field 'services': service 'plant' needs 'occupancy/actual'"):
        build_plan(sc)
    table.write_text('[[services]]\nname = "x"\ncore = "nowhere.core:Nothing"\n')
    with pytest.raises(ConfigError, match="cannot import 'nowhere.core:Nothing'"):
        build_plan(load_scenario(_with_table(make_scenario("bad2", hours=1.0), table)))
    table.write_text('[[services]]\nname = "x"\ncore = "a:B"\nevery = 3\n')
    with pytest.raises(ConfigError, match=r"services\[0\].every': unknown key"):
        build_plan(load_scenario(_with_table(make_scenario("bad3", hours=1.0), table)))


@pytest.fixture
def stub_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(STUBS))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(STUBS), os.environ.get("PYTHONPATH", "")]))


def test_a_replaced_plant_runs_with_no_runtime_change(make_scenario, tmp_path, stub_on_path):
    """Only the services table differs; both modes run the stub, byte-identically."""
    from thermalsim.deploy.launch import Launcher

    table = _table_with(tmp_path, {"plant": "stub_plant:StubPlantCore"})
    path = _with_table(make_scenario("stub", hours=1.0, controller="schedule-original", spot=True), table)
    sc = load_scenario(path)
    plan = build_plan(sc)
    assert plan.row("plant").module == "thermalsim.runtime.shell"      # generic process entry point
    a = run_inprocess(sc, tmp_path / "inproc" / "run.mcap", progress=False)
    run = load_run(a)
    assert run.complete and run.n_ticks == 120
    assert (run.heating_kw == 0).all() and (run.fan_kw > 0).any()      # the stub's model, not the real plant
    res = Launcher(sc, str(path), tmp_path / "multi", progress=False).run()
    assert res.exit_code == 0, res.message
    assert res.mcap_path is not None and res.mcap_path.read_bytes() == a.read_bytes()


def test_causality_doc_table_is_generated_from_the_declarations():
    """docs/causality.md carries the table tools/gen_docs.py derives from the bundled winter
    MPC scenario's declarations; regenerate it when a declaration changes."""
    sys.path.insert(0, str(Path(__file__).parent.parent / "tools"))
    try:
        import gen_docs
    finally:
        sys.path.pop(0)
    begin, end = gen_docs.BEGIN, gen_docs.END
    for doc, table in (("causality.md", gen_docs.causality_table()), ("architecture.md", gen_docs.services_table())):
        text = (DOCS / doc).read_text()
        assert begin in text and end in text, doc
        block = text.split(begin, 1)[1].split(end, 1)[0].strip()
        assert block == table.strip(), f"docs/{doc} is stale: run python tools/gen_docs.py"


def test_observers_see_every_message_as_it_streams(make_scenario, tmp_path):
    """The in-process observer hook: (topic suffix, message) for every message, in order; the
    energy accumulated while the run streams equals the recording's."""
    sc = load_scenario(make_scenario("obs", hours=1.0, controller="reactive", spot=True))
    seen: list[tuple[str, int]] = []
    energy = [0.0]

    def watch(topic, msg):
        seen.append((topic, msg.tick))
        if topic == "plant/ahu":
            energy[0] += msg.power_kw * 30 / 3600

    path = run_inprocess(sc, tmp_path / "run.mcap", progress=False, observers=[watch])
    run = load_run(path)
    recorded = [m for m in read_recording(path)[0]]
    assert len(seen) == len(recorded)                                   # every recorded message, once
    assert energy[0] == pytest.approx(float(run.power_kw.sum()) * 30 / 3600, rel=1e-12)
    ticks_of_ahu = [k for t, k in seen if t == "plant/ahu"]
    assert ticks_of_ahu == sorted(ticks_of_ahu) == list(range(120))    # in simulated-time order per topic


def test_the_steppers_precomputed_schedule_is_the_declarations_readiness_rule(tmp_path) -> None:
    """Stepper's schedule (built once, a day long for the logger) equals ``required_at`` tick by
    tick for every service of a run with every kind of rate (every tick, decision period, day)
    and lag (a command delay of 3 ticks)."""
    from thermalsim.runtime.plan import build_plan
    from thermalsim.runtime.stepper import Stepper
    from thermalsim.scenario import bundled_scenario_path, load_scenario

    delayed = tmp_path / "delayed.toml"
    text = bundled_scenario_path("winter-day").read_text()
    delayed.write_text(text.replace("[plant]", "[plant]\ncommand_delay_ticks = 3") if "[plant]" in text
                       else text + "\n[plant]\ncommand_delay_ticks = 3\n")
    for sc in (load_scenario("winter-day"), load_scenario(delayed)):
        plan = build_plan(sc)
        for name in plan.names:
            spec = plan.spec(name)
            st = Stepper(object(), spec, sc.n_ticks)  # type: ignore[arg-type]
            fresh = spec.with_inputs(spec.inputs)          # an empty required_at cache
            for k in range(0, 2 * spec.period_ticks + spec.max_lag_ticks + 3):
                assert st.required(k) == fresh.required_at(k), (name, k)
    assert load_scenario(delayed).command_delay_ticks == 3


def test_tick_inputs_get_each_is_get_per_topic_and_names_what_is_missing_or_undeclared():
    """``TickInputs.get_each`` (one call for several same-tick inputs) returns what ``get`` does
    per topic, and raises ``get``'s errors: a missing message and an undeclared topic named."""
    from thermalsim.runtime.core import InputError, TickInputs

    by_tick = {4: {"a": "msg-a", "b": "msg-b"}, 3: {"a": "old-a"}}
    allowed = frozenset({("a", 0), ("b", 0), ("c", 0), ("a", 1)})
    inputs = TickInputs(4, by_tick, allowed)
    assert inputs.get_each(("b", "a")) == [inputs.get("b"), inputs.get("a")] == ["msg-b", "msg-a"]
    assert inputs.get_each(()) == []
    with pytest.raises(InputError, match="no message on 'c' for tick 4"):
        inputs.get_each(("a", "c"))
    with pytest.raises(InputError, match="'d' .lag 0. is not declared"):
        inputs.get_each(("a", "d"))
    assert TickInputs(5, by_tick, allowed).get_each(()) == []
