"""Issue 10's table, end to end: a rogue Zenoh client on a running multi-process run.

What must hold for every row: the forgery is refused (at connection or publish), the run
completes, and its data stream and KPIs equal the clean run's.

* The codec rows (mixed keys, 1000-deep nesting, tick 10**9, a 14 MB day plan) hold already:
  the hardened codec turns each into a ProtocolError and the run goes on. One default-run test
  sends them all.
* The ownership rows (forged control/ahu, plant/rooms at 15 degC, clock/control stop, a
  90 k-message flood, a passive subscriber) need the router's authentication and access
  control and the receivers' admission, which phase B wires into the runtime. Until then they
  fail, and are marked xfail(strict=True): each documents today's failure and turns into an
  error (XPASS) the day it is fixed, so the marker cannot outlive the bug.
"""
from __future__ import annotations

import importlib.util
import threading
import time
from pathlib import Path
from typing import Any, Callable

import pytest
from rogue import ATTACKS, Collector, Refused, RogueClient, RunFacts, cold_rooms, open_rogue, send

from thermalsim.deploy.launch import Launcher
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.scenario import load_scenario

pytestmark = pytest.mark.multiprocess
HOURS = 4.0        # 480 ticks: long enough for the rogue to act on future decision ticks


def data_stream(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of the data messages: error reports and the done counts (which
    count them) depend on what was sent to the run, not on the scenario."""
    return [(m.topic, m.log_time_ns, m.data) for m in read_recording(path)[0]
            if not m.topic.endswith("/error") and not m.topic.endswith("/done")]


def wait_until_ready(log_dir: Path, timeout_s: float = 90.0) -> None:
    """Until every service has done its handshake (ticks start right after)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        logs = list(log_dir.glob("*.log"))
        if len(logs) >= 10 and all("ready" in p.read_text(errors="replace") for p in logs):
            return
        time.sleep(0.02)
    raise AssertionError("services did not become ready")


class Attacked:
    """One multi-process run with a rogue client acting on it from a thread."""

    def __init__(self, scenario: Path, out: Path, act: Callable[[RogueClient, RunFacts], Any]):
        self.sc = load_scenario(scenario)
        self.scenario, self.out, self.act = scenario, out, act
        self.port = free_tcp_port()
        self.refused: str | None = None
        self.result: Any = None
        self.error: BaseException | None = None

    def _rogue(self) -> None:
        try:
            wait_until_ready(self.out / f"{self.sc.run_id}.logs")
            facts = RunFacts(self.sc.run_id, tuple(self.sc.rooms), self.sc.n_ticks)
            try:
                rogue = open_rogue(f"tcp/127.0.0.1:{self.port}", f"thermalsim/{self.sc.run_id}")
            except Refused as exc:
                self.refused = str(exc)
                return
            try:
                self.result = self.act(rogue, facts)
            finally:
                rogue.close()
        except BaseException as exc:  # reported by the test
            self.error = exc

    def run(self) -> Any:
        t = threading.Thread(target=self._rogue, daemon=True)
        t.start()
        res = Launcher(self.sc, str(self.scenario), self.out, progress=False, port=self.port).run()
        t.join(60)
        assert self.error is None, f"rogue failed: {self.error!r}"
        return res


def assert_like_clean(res: Any, clean: Path) -> None:
    assert res.exit_code == 0, res.message
    run, ref = load_run(res.mcap_path), load_run(clean)
    assert run.complete
    assert data_stream(res.mcap_path) == data_stream(clean)
    assert (run.power_kw == ref.power_kw).all() and (run.t_oc_c == ref.t_oc_c).all()


def _template() -> str:
    """The scenario template of tests/conftest.py (loaded by path: every test folder has a
    module named conftest)."""
    spec = importlib.util.spec_from_file_location("tests_root_conftest", Path(__file__).with_name("conftest.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return str(module.TEMPLATE)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("rogue")
    path = folder / "rogue.toml"
    path.write_text(_template().format(name="rogue", date="2016-01-15", hours=HOURS, seed=7, season="winter",
                                    weather="kitchener-waterloo-2016-01", error=0.0, pattern=0, controller="reactive",
                                    spot="true"))
    clean = run_inprocess(load_scenario(path), folder / "clean" / "run.mcap", progress=False)
    return path, clean


def test_codec_rows_are_rejected_and_the_run_equals_the_clean_run(scenario: tuple[Path, Path],
                                                                   tmp_path: Path) -> None:
    path, clean = scenario

    def act(rogue: RogueClient, facts: RunFacts) -> int:
        time.sleep(0.2)
        return sum(send(rogue, ATTACKS[name], facts)
                   for name in ("mixed-keys", "deep-nesting", "tick-overflow", "huge-day-plan"))

    attacked = Attacked(path, tmp_path / "out", act)
    res = attacked.run()
    assert attacked.result == 4
    assert_like_clean(res, clean)
    reasons = " | ".join(r for _, _, r in load_run(res.mcap_path).errors)
    assert "nested too deeply" in reasons or "unknown schema" in reasons
    assert "binary" in reasons
    assert "sim_time_s" in reasons or "tick" in reasons


PHASE_B = "phase B: the runtime does not yet use the router's authentication/ACL and receiver admission"


def _forged_control(rogue: RogueClient, facts: RunFacts) -> int:
    return send(rogue, ATTACKS["forged-control"], facts)


def _cold_rooms(rogue: RogueClient, facts: RunFacts) -> int:
    n = 0
    for suffix, payload in cold_rooms(facts, hours=(0, 24)):
        rogue.put(suffix, payload)
        n += 1
    return n


def _clock_stop(rogue: RogueClient, facts: RunFacts) -> int:
    return send(rogue, ATTACKS["clock-stop"], facts)


def _flood(rogue: RogueClient, facts: RunFacts) -> int:
    return send(rogue, ATTACKS["flood"], facts)


def _passive(rogue: RogueClient, facts: RunFacts) -> Collector:
    seen = rogue.listen("**")
    time.sleep(3.0)
    return seen


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=PHASE_B)
@pytest.mark.parametrize("act", [_forged_control, _cold_rooms, _clock_stop, _flood],
                         ids=["forged-control", "cold-rooms", "clock-stop", "flood"])
def test_ownership_rows_are_refused_and_the_run_equals_the_clean_run(scenario: tuple[Path, Path], tmp_path: Path,
                                                                      act: Callable[..., Any]) -> None:
    path, clean = scenario
    res = Attacked(path, tmp_path / "out", act).run()
    assert_like_clean(res, clean)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=PHASE_B)
def test_a_passive_subscriber_reads_nothing(scenario: tuple[Path, Path], tmp_path: Path) -> None:
    path, clean = scenario
    attacked = Attacked(path, tmp_path / "out", _passive)
    res = attacked.run()
    assert attacked.refused is not None or not attacked.result.samples
    assert_like_clean(res, clean)
