"""Issue 10's table, end to end: a rogue Zenoh client on a running multi-process run.

What must hold for every row: the forgery is refused (at connection or publish), the run
completes, and its data stream and KPIs equal the clean run's (the comparison leaves out
``svc/*/error`` and ``diag/``: what is reported depends on what was sent, docs/security.md).

* Without the run's credentials a client cannot connect at all.
* With credentials stolen from the run's secrets folder (the stated limit: the same OS user
  can read them), a service's puts on keys it does not own are dropped by the router - no
  receiver ever sees one, so nothing is even reported - and a subscriber on ``**`` receives
  only what that service may read.
* On the thief's own keys, hostile payloads (mixed keys, 1000-deep nesting, tick 10**9) are
  refused by the codec, a 14 MB day plan by the router's size filter, and a 90 k flood of
  duplicates by admission, with a bounded number of reports.
"""
from __future__ import annotations

import importlib.util
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import pytest
from rogue import (
    ATTACKS, Collector, Refused, RogueClient, RunFacts, ca_of, cold_rooms, open_rogue, send, stolen_credential,
)

from thermalsim.deploy.launch import Launcher
from thermalsim.recording.reader import load_run, read_recording
from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.inprocess import run_inprocess
from thermalsim.runtime.plan import build_plan
from thermalsim.scenario import load_scenario

pytestmark = pytest.mark.multiprocess
HOURS = 8.0        # 960 ticks: long enough for the rogue to act while the run goes on

Act = Callable[[Mapping[str, RogueClient], RunFacts], Any]


def data_stream(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of the data messages: error reports and diagnostics depend on
    what was sent to the run (and on the machine), not on the scenario."""
    return [(m.topic, m.log_time_ns, m.data) for m in read_recording(path)[0]
            if not m.topic.endswith("/error") and "/diag/" not in m.topic]


def error_reports(path: Path) -> list[str]:
    return [r for _, _, r in load_run(path).errors]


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
    """One multi-process run with rogue clients acting on it from a thread. ``identities``:
    the services whose stolen credentials the rogue uses (None: no credentials at all);
    ``name#label`` opens another session with the same credentials."""

    def __init__(self, scenario: Path, out: Path, act: Act, identities: tuple[str | None, ...]):
        self.sc = load_scenario(scenario)
        self.scenario, self.out, self.act, self.identities = scenario, out, act, identities
        self.port = free_tcp_port()
        self.refused: dict[str | None, str] = {}
        self.result: Any = None
        self.during_run = False
        self.error: BaseException | None = None

    @property
    def final(self) -> Path:
        return self.out / f"{self.sc.run_id}.mcap"

    def _rogue(self) -> None:
        rogues: dict[str, RogueClient] = {}
        try:
            wait_until_ready(self.out / f"{self.sc.run_id}.logs")
            facts = RunFacts(self.sc.run_id, tuple(self.sc.rooms), self.sc.n_ticks)
            root = f"thermalsim/{self.sc.run_id}"
            for who in self.identities:
                cred = stolen_credential(self.out, self.sc.run_id, who.split("#")[0]) if who else None
                try:
                    rogues[who or "anonymous"] = open_rogue(f"tcp/127.0.0.1:{self.port}", root, cred,
                                                            ca_certificate=ca_of(self.out, self.sc.run_id))
                except Refused as exc:
                    self.refused[who] = str(exc)
            if rogues:
                time.sleep(0.5)            # the run is under way (the sources are past tick 1)
                self.during_run = not self.final.exists()
                self.result = self.act(rogues, facts)
        except BaseException as exc:  # reported by the test
            self.error = exc
        finally:
            for r in rogues.values():
                r.close()

    def run(self) -> Any:
        t = threading.Thread(target=self._rogue, daemon=True)
        t.start()
        res = Launcher(self.sc, str(self.scenario), self.out, progress=False, port=self.port).run()
        t.join(120)
        assert not t.is_alive(), "the rogue never finished"
        assert self.error is None, f"rogue failed: {self.error!r}"
        assert not (self.out / f"{self.sc.run_id}.secrets").exists(), "the run's secrets outlived it"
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


# -- without credentials ----------------------------------------------------------------------------

def test_a_client_without_the_runs_credentials_cannot_connect(scenario: tuple[Path, Path], tmp_path: Path) -> None:
    """Every row of the table, tried by a new user's client: the router refuses the session."""
    path, clean = scenario
    attacked = Attacked(path, tmp_path / "out", lambda rogues, facts: None, (None,))
    res = attacked.run()
    assert None in attacked.refused, "a client without credentials was let in"
    assert_like_clean(res, clean)
    assert error_reports(res.mcap_path) == []


# -- with another service's stolen credentials --------------------------------------------------------

def _every_ownership_row(rogues: Mapping[str, RogueClient], facts: RunFacts) -> dict[str, Any]:
    """Forged control for every decision tick, rooms at 15 degC for every tick, clock stop, a
    90 k flood on the weather's key, and a subscriber on everything."""
    rogue = rogues["spot-room1"]
    listener = rogues["spot-room1#listen"]                # another session: a session hears its own puts
    seen, granted = listener.listen("**"), listener.listen("plant/rooms")
    sent = send(rogue, ATTACKS["forged-control"], facts)
    sent += _cold_rooms(rogues, facts)
    sent += send(rogue, ATTACKS["clock-stop"], facts)
    sent += send(rogue, ATTACKS["flood"], facts)
    time.sleep(1.0)
    return {"sent": sent, "seen": seen, "granted": granted}


def test_stolen_credentials_of_another_service_change_nothing(scenario: tuple[Path, Path], tmp_path: Path) -> None:
    path, clean = scenario
    attacked = Attacked(path, tmp_path / "out", _every_ownership_row, ("spot-room1", "spot-room1#listen"))
    res = attacked.run()
    assert attacked.during_run, "the run ended before the rogue acted"
    assert attacked.result["sent"] > 90_000
    assert_like_clean(res, clean)
    # the router dropped every forged put: no receiver saw one, so none was even reported
    assert error_reports(res.mcap_path) == []
    # and the thief's subscriber on '**' got only what spot-room1 may read
    sc = load_scenario(path)
    allowed = {f"thermalsim/{sc.run_id}/{k}" for k in build_plan(sc).graph.access_suffixes()["spot-room1"]["subscribe"]}
    seen: Collector = attacked.result["seen"]
    assert attacked.result["granted"].keys(), "the stolen credential's own subscription must still work"
    assert set(seen.keys()) <= allowed, sorted(set(seen.keys()) - allowed)[:5]


# -- on the thief's own keys ------------------------------------------------------------------------

def test_hostile_payloads_on_the_owners_keys_are_refused(scenario: tuple[Path, Path], tmp_path: Path) -> None:
    """The codec rows (each sent with the owner's stolen credentials, so that it reaches the
    receivers): refused by the codec; the 14 MB day plan by the router's size filter."""
    path, clean = scenario

    def act(rogues: Mapping[str, RogueClient], facts: RunFacts) -> int:
        n = send(rogues["weather"], ATTACKS["mixed-keys"], facts)
        n += send(rogues["plant"], ATTACKS["deep-nesting"], facts)
        n += send(rogues["weather"], ATTACKS["tick-overflow"], facts)
        n += send(rogues["occupancy"], ATTACKS["huge-day-plan"], facts)
        time.sleep(0.5)
        return n

    attacked = Attacked(path, tmp_path / "out", act, ("weather", "plant", "occupancy"))
    res = attacked.run()
    assert attacked.result == 4 and attacked.during_run
    assert_like_clean(res, clean)
    reasons = " | ".join(error_reports(res.mcap_path))
    assert "nested too deeply" in reasons or "unknown schema" in reasons
    assert "binary" in reasons
    assert "outside this run's ticks" in reasons
    assert "day-plan" not in reasons          # dropped at the router: no receiver spent work on it


def test_a_flood_on_the_thiefs_own_key_gives_a_bounded_number_of_reports(scenario: tuple[Path, Path],
                                                                          tmp_path: Path) -> None:
    """90 k copies of a weather/actual the run is past (the issue: 317,520 error reports and an
    aborted run). Receivers that stepped past the tick drop them; the recorder refuses them as
    duplicates, three reports and then summaries."""
    path, clean = scenario
    attacked = Attacked(path, tmp_path / "out", lambda rogues, facts: send(rogues["weather"], ATTACKS["flood"], facts),
                        ("weather",))
    res = attacked.run()
    assert attacked.result == 90_000 and attacked.during_run
    assert_like_clean(res, clean)
    reports = load_run(res.mcap_path).errors
    assert 0 < len(reports) <= 20, reports[:30]
    # all about the flooded key (a receiver may also see a copy that arrived damaged: refused
    # as malformed, reported once)
    assert {topic for _, topic, _ in reports} == {"weather/actual"}, reports
    assert any("duplicate" in r for _, _, r in reports)


# -- each row on its own (slow: one run per row) ---------------------------------------------------------

def _forged_control(rogues: Mapping[str, RogueClient], facts: RunFacts) -> int:
    return send(next(iter(rogues.values())), ATTACKS["forged-control"], facts)


def _cold_rooms(rogues: Mapping[str, RogueClient], facts: RunFacts) -> int:
    rogue = next(iter(rogues.values()))      # the first identity
    n = 0
    for suffix, payload in cold_rooms(facts, hours=(0, 24)):
        rogue.put(suffix, payload)
        n += 1
    return n


def _clock_stop(rogues: Mapping[str, RogueClient], facts: RunFacts) -> int:
    return send(next(iter(rogues.values())), ATTACKS["clock-stop"], facts)


def _flood(rogues: Mapping[str, RogueClient], facts: RunFacts) -> int:
    return send(next(iter(rogues.values())), ATTACKS["flood"], facts)


@pytest.mark.slow
@pytest.mark.parametrize("act, thief", [(_forged_control, "plant"), (_cold_rooms, "controller"),
                                        (_clock_stop, "logger"), (_flood, "spot-room1")],
                         ids=["forged-control", "cold-rooms", "clock-stop", "flood"])
def test_each_ownership_row_is_refused_at_publish(scenario: tuple[Path, Path], tmp_path: Path,
                                                  act: Act, thief: str) -> None:
    path, clean = scenario
    attacked = Attacked(path, tmp_path / "out", act, (thief,))
    res = attacked.run()
    assert attacked.during_run and attacked.result > 0
    assert_like_clean(res, clean)
    assert error_reports(res.mcap_path) == []


@pytest.mark.slow
def test_a_passive_subscriber_reads_only_its_grant(scenario: tuple[Path, Path], tmp_path: Path) -> None:
    path, clean = scenario

    def act(rogues: Mapping[str, RogueClient], facts: RunFacts) -> Collector:
        seen = rogues["weather"].listen("**")
        time.sleep(2.0)
        return seen

    attacked = Attacked(path, tmp_path / "out", act, ("weather",))
    res = attacked.run()
    assert_like_clean(res, clean)
    # the weather source reads only the clock
    assert {k.rsplit("/", 2)[-2] for k in attacked.result.keys()} <= {"clock"}
