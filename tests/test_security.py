"""Authentication, topic ownership and TLS with a REAL Zenoh router and real client sessions
(thermalsim/runtime/security.py). Negative results are shown by effect: a dropped put raises
nothing, so each check waits for a later, allowed message from the same session (one link,
in order) and then asserts the forged one never arrived."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest
from rogue import ATTACKS, Collector, Refused, RogueClient, RunFacts, open_rogue, send

from thermalsim.protocols import SpotCommand, encode
from thermalsim.runtime.bus import free_tcp_port
from thermalsim.runtime.certificates import make_tls_files
from thermalsim.runtime.security import (
    ROUTER_USER, Credential, Grant, SecurityConfigError, access_control, check_listen_endpoints, client_config,
    issue_credentials, read_credential, redacted, router_config, service_grant, size_filters, to_zenoh,
    write_credentials,
)

RUN_ID = "sec-run"
ROOT = f"thermalsim/{RUN_ID}"
FACTS = RunFacts(RUN_ID, ("room1", "room2"), n_ticks=120)

#: a run's services in miniature: who publishes and who reads what
GRANTS: dict[str, Grant] = {
    "weather": service_grant("weather", ["weather/*", "svc/weather/*"], ["clock/*"]),
    "occupancy": service_grant("occupancy", ["occupancy/*", "svc/occupancy/*"], ["clock/*"]),
    "plant": service_grant("plant", ["plant/*", "svc/plant/*"],
                           ["clock/*", "weather/actual", "occupancy/actual", "control/ahu", "spot/*/command"]),
    "controller": service_grant("controller", ["control/*", "svc/controller/*"],
                                ["clock/*", "plant/rooms", "weather/*", "occupancy/*"]),
    "spot-room1": service_grant("spot-room1", ["spot/room1/command", "svc/spot-room1/*"],
                                ["clock/*", "plant/rooms", "occupancy/actual"]),
    "logger": service_grant("logger", ["svc/logger/*"], ["**"]),
}
#: topic -> largest message (bytes) the router lets through
SIZES = {"plant/*": 4096, "occupancy/day-plan": 100_000, "weather/*": 4096, "control/*": 4096,
         "spot/*/command": 1024, "clock/*": 1024}


class Router:
    """The run's router in this process (the coordinator's session in a real run)."""

    def __init__(self, folder: Path, *, tls: bool = False):
        import zenoh
        self.creds = issue_credentials(GRANTS)
        self.files = write_credentials(folder / "secrets", self.creds)
        self.tls = make_tls_files(folder / "tls", ["127.0.0.1", "localhost"]) if tls else None
        proto = "tls" if tls else "tcp"
        self.endpoint = f"{proto}/127.0.0.1:{free_tcp_port()}"
        conf = router_config([self.endpoint], router=self.creds[ROUTER_USER], dictionary_file=self.files.dictionary,
                             acl=access_control(ROOT, GRANTS), tls=self.tls, size_limits=size_filters(ROOT, SIZES),
                             max_message_bytes=1 << 20)
        self.session = zenoh.open(to_zenoh(conf))

    def client(self, name: str | None, *, password: str | None = None, ca: bool = True) -> RogueClient:
        cred = None if name is None else Credential(name, password or self.creds[name].password)
        ca_file = self.tls.ca_certificate if (self.tls and ca) else None
        return open_rogue(self.endpoint, ROOT, cred, ca_certificate=ca_file)

    def close(self) -> None:
        self.session.close()


@pytest.fixture(scope="module")
def router(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Router]:
    r = Router(tmp_path_factory.mktemp("router"))
    yield r
    r.close()


def settle(publisher: RogueClient, suffix: str, seen: Collector) -> None:
    """Put a marker until the subscriber has it: the subscription has reached the router."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        publisher.put(suffix, b"settle")
        if seen.wait_for(lambda s: any(p == b"settle" for _, p in s), 0.2):
            return
    raise AssertionError(f"subscription on {suffix} never became active")


def marker(sender: RogueClient, suffix: str, seen: Collector, tag: bytes) -> None:
    """A later, allowed put from the same session: once it arrives, anything sent before it
    would have arrived too (one link, in order)."""
    sender.put(suffix, tag)
    assert seen.wait_for(lambda s: any(p == tag for _, p in s), 10), f"marker {tag!r} never arrived"


# -- authentication ------------------------------------------------------------------------------

@pytest.mark.parametrize("who, password", [(None, None), ("plant", "wrong-password"), ("nobody", "x" * 43),
                                           (ROUTER_USER, None)])
def test_a_client_without_valid_credentials_cannot_connect(router: Router, who: str | None,
                                                           password: str | None) -> None:
    if who == ROUTER_USER:        # the router's own pair is not in the dictionary: no one logs in as the router
        password = router.creds[ROUTER_USER].password
    with pytest.raises(Refused):
        router.client(who, password=password)


def test_credentials_are_random_per_run_private_and_never_printed(tmp_path: Path) -> None:
    a, b = issue_credentials(["plant", "logger"]), issue_credentials(["plant", "logger"])
    assert a["plant"].password != b["plant"].password and len(a["plant"].password) >= 40
    assert "password" not in repr(a["plant"]).replace("password=", "") and a["plant"].password not in repr(a)
    files = write_credentials(tmp_path / "s", a)
    assert stat.S_IMODE(files.folder.stat().st_mode) == 0o700
    for p in [files.dictionary, *files.per_service.values()]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert files.dictionary.read_text().splitlines() == sorted(
        f"{c.user}:{c.password}" for n, c in a.items() if n != ROUTER_USER)
    assert read_credential(files.per_service["plant"]) == a["plant"]
    conf = client_config("tcp/127.0.0.1:7447", a["plant"])
    assert a["plant"].password not in json.dumps(redacted(conf))
    assert conf["transport"]["auth"]["usrpwd"]["password"] == a["plant"].password   # the original is intact
    os.chmod(files.per_service["plant"], 0o644)
    with pytest.raises(SecurityConfigError, match="chmod 600"):
        read_credential(files.per_service["plant"])
    (tmp_path / "bad.json").write_text("{not json")
    os.chmod(tmp_path / "bad.json", 0o600)
    with pytest.raises(SecurityConfigError, match="line 1"):
        read_credential(tmp_path / "bad.json")
    with pytest.raises(SecurityConfigError, match="reserved"):
        issue_credentials(["coordinator"])
    with pytest.raises(SecurityConfigError):
        Credential("a:b", "pw")


# -- topic ownership -----------------------------------------------------------------------------

def test_a_service_publishes_on_its_keys_and_its_puts_on_others_keys_never_arrive(router: Router) -> None:
    logger, spot, controller, plant = (router.client(n) for n in ("logger", "spot-room1", "controller", "plant"))
    try:
        everything = logger.listen("**")
        rooms_at_spot = spot.listen("plant/rooms")
        settle(plant, "plant/rooms", rooms_at_spot)
        settle(plant, "plant/rooms", everything)
        # the controller's credentials forge plant/rooms and the clock; then put on their own key
        controller.put("plant/rooms", b"forged-rooms")
        controller.put("clock/control", b"forged-stop")
        controller.put("spot/room1/command", b"forged-spot")
        marker(controller, "control/ahu", everything, b"controller-marker")
        plant.put("plant/rooms", b"genuine-rooms")
        assert rooms_at_spot.wait_for(lambda s: any(p == b"genuine-rooms" for _, p in s))
        marker(plant, "plant/ahu", everything, b"plant-marker")
        payloads = [p for _, p in everything.samples] + [p for _, p in rooms_at_spot.samples]
        assert not any(p.startswith(b"forged") for p in payloads)
        assert (f"{ROOT}/control/ahu", b"controller-marker") in everything.samples
    finally:
        for c in (logger, spot, controller, plant):
            c.close()


def test_a_subscriber_cannot_read_topics_it_was_not_granted(router: Router) -> None:
    spot, plant, controller, logger = (router.client(n) for n in ("spot-room1", "plant", "controller", "logger"))
    try:
        wide = spot.listen("**")                  # a passive subscriber with stolen spot credentials
        ahu = spot.listen("control/ahu")
        everything = logger.listen("**")
        granted = spot.listen("plant/rooms")
        settle(plant, "plant/rooms", granted)
        settle(plant, "plant/rooms", everything)
        controller.put("control/ahu", b"secret-command")
        plant.put("plant/ahu", b"secret-power")
        assert everything.wait_for(lambda s: {b"secret-command", b"secret-power"} <= {p for _, p in s})
        marker(plant, "plant/rooms", granted, b"rooms-marker")
        time.sleep(0.2)
        assert b"secret-command" not in [p for _, p in wide.samples + ahu.samples]
        assert b"secret-power" not in [p for _, p in wide.samples]
        assert {k for k, _ in wide.samples} == {f"{ROOT}/plant/rooms"}     # only what it was granted
    finally:
        for c in (spot, plant, controller, logger):
            c.close()


def test_liveliness_tokens_cannot_be_forged(router: Router) -> None:
    import zenoh
    logger, rogue = router.client("logger"), router.client("spot-room1")
    try:
        seen: list[str] = []
        logger.session.liveliness().declare_subscriber(
            f"{ROOT}/alive/*", lambda s: seen.append(str(s.key_expr)) if s.kind == zenoh.SampleKind.PUT else None,
            history=True)
        forged = rogue.session.liveliness().declare_token(f"{ROOT}/alive/plant")
        own = rogue.session.liveliness().declare_token(f"{ROOT}/alive/spot-room1")
        deadline = time.monotonic() + 10
        while f"{ROOT}/alive/spot-room1" not in seen and time.monotonic() < deadline:
            time.sleep(0.02)
        assert f"{ROOT}/alive/spot-room1" in seen
        assert f"{ROOT}/alive/plant" not in seen
        forged.undeclare()
        own.undeclare()
    finally:
        logger.close()
        rogue.close()


def test_the_routers_own_clock_reaches_clients_and_no_client_can_fake_it(router: Router) -> None:
    plant, logger = router.client("plant"), router.client("logger")
    try:
        clock = plant.listen("clock/*")
        deadline = time.monotonic() + 10
        while not clock.samples and time.monotonic() < deadline:
            router.session.put(f"{ROOT}/clock/tick", b"tick-from-coordinator")
            time.sleep(0.05)
        assert clock.samples
        n = len(clock.samples)
        everything = logger.listen("**")
        settle(plant, "plant/rooms", everything)
        send(logger, ATTACKS["clock-stop"], FACTS)               # stolen logger credentials
        marker(logger, "svc/logger/error", everything, b"logger-marker")
        assert len(clock.samples) == n
    finally:
        plant.close()
        logger.close()


def test_oversize_puts_are_dropped_at_the_router(router: Router) -> None:
    occupancy, logger = router.client("occupancy"), router.client("logger")
    try:
        everything = logger.listen("**")
        settle(occupancy, "occupancy/actual", everything)
        sent = send(occupancy, ATTACKS["huge-day-plan"], FACTS)    # 14 MB: above rx max_message_size
        occupancy.put("occupancy/day-plan", b"x" * 100_001)        # one byte above its topic's size filter
        occupancy.put("occupancy/day-plan", b"y" * 100_000)        # exactly at the limit: passes
        # 60 s: the router first drops the 14 MB put, which under a loaded 2-core machine took
        # longer than the default 10 s; waiting longer for a message that must arrive weakens nothing.
        assert everything.wait_for(lambda s: any(p == b"y" * 100_000 for _, p in s), timeout_s=60.0)
        marker(occupancy, "occupancy/actual", everything, b"occ-marker")
        sizes = [len(p) for k, p in everything.samples if k.endswith("day-plan")]
        assert sent == 1 and sizes == [100_000]
    finally:
        occupancy.close()
        logger.close()


def test_a_flood_from_stolen_credentials_reaches_only_granted_keys(router: Router) -> None:
    """The flood row: with ACL, a thief of the weather credentials can still flood weather/*
    (its own keys) - admission and the rejection log bound the reports (test_admission.py) -
    but not a single message lands on anyone else's key."""
    weather, logger = router.client("weather"), router.client("logger")
    try:
        everything = logger.listen("**")
        settle(weather, "weather/actual", everything)
        facts = FACTS
        for i, (suffix, payload) in enumerate(ATTACKS["flood"](facts)):
            if i >= 5000:
                break
            weather.put("plant/rooms" if i % 2 else suffix, payload, block=True)   # counted: none dropped on a loaded machine
        marker(weather, "weather/forecast", everything, b"weather-marker")
        keys = {k for k, _ in everything.samples}
        assert f"{ROOT}/plant/rooms" not in keys
        assert sum(1 for k in everything.keys() if k.endswith("weather/actual")) >= 2500 - 10
    finally:
        weather.close()
        logger.close()


# -- configuration rules ------------------------------------------------------------------------

def test_access_control_shape() -> None:
    acl = access_control(ROOT, GRANTS)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    ids = [r["id"] for r in acl["rules"]]
    assert len(ids) == len(set(ids))
    assert {p["subjects"][0] for p in acl["policies"]} == {s["id"] for s in acl["subjects"]}
    plant_put = next(r for r in acl["rules"] if r["id"] == "plant/publish")
    assert plant_put["key_exprs"] == [f"{ROOT}/plant/*", f"{ROOT}/svc/plant/*"] and plant_put["flows"] == ["ingress"]
    with pytest.raises(SecurityConfigError, match="invalid key"):
        access_control(ROOT, {"x": Grant(publish=("bad key",))})


@pytest.mark.parametrize("endpoint, ok", [
    ("tcp/127.0.0.1:7447", True), ("tcp/localhost:7447", True), ("tcp/[::1]:7447", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/192.0.2.10:7447", False), ("tls/0.0.0.0:7447", "tls"),
    ("udp/127.0.0.1:7447", True), ("nonsense", False), ("tcp/127.0.0.1:0", False),
])
def test_only_loopback_may_listen_without_tls(endpoint: str, ok: object, tmp_path: Path) -> None:
    if ok is True:
        check_listen_endpoints([endpoint], None)
    elif ok == "tls":
        with pytest.raises(SecurityConfigError, match="certificate"):
            check_listen_endpoints([endpoint], None)
        check_listen_endpoints([endpoint], make_tls_files(tmp_path, ["127.0.0.1"]))
    else:
        with pytest.raises(SecurityConfigError):
            check_listen_endpoints([endpoint], None)


# -- TLS -----------------------------------------------------------------------------------------

def test_tls_on_loopback_with_generated_certificates(tmp_path: Path) -> None:
    router = Router(tmp_path, tls=True)
    try:
        assert stat.S_IMODE(router.tls.private_key.stat().st_mode) == 0o600      # type: ignore[union-attr]
        plant, logger = router.client("plant"), router.client("logger")
        everything = logger.listen("**")
        settle(plant, "plant/rooms", everything)
        plant.close()
        logger.close()
        with pytest.raises(Refused):                     # no CA: the router's certificate is not trusted
            router.client("plant", ca=False)
        other_ca = make_tls_files(tmp_path / "other", ["127.0.0.1"])
        with pytest.raises(Refused):                     # a CA that did not sign the router's certificate
            open_rogue(router.endpoint, ROOT, router.creds["plant"], ca_certificate=other_ca.ca_certificate)
        with pytest.raises(Refused):                     # TLS but no password
            open_rogue(router.endpoint, ROOT, None, ca_certificate=router.tls.ca_certificate)  # type: ignore[union-attr]
        with pytest.raises(Refused):                     # plain TCP on the TLS port
            open_rogue(router.endpoint.replace("tls/", "tcp/"), ROOT, router.creds["plant"])
    finally:
        router.close()


# -- separate processes --------------------------------------------------------------------------

ROUTER_SCRIPT = r"""
import json, sys, time, zenoh
from pathlib import Path
from thermalsim.runtime.security import *
spec = json.loads(sys.argv[1])
grants = {k: Grant(**{f: tuple(v) if isinstance(v, list) else v for f, v in g.items()}) for k, g in spec["grants"].items()}
creds = read_credential(spec["router_cred"])
conf = router_config([spec["endpoint"]], router=creds, dictionary_file=spec["dictionary"],
                     acl=access_control(spec["root"], grants))
with zenoh.open(to_zenoh(conf)) as s:
    print("listening", flush=True)
    sys.stdin.read()       # until the test closes our stdin
"""

CLIENT_SCRIPT = r"""
import json, sys, time, zenoh
from thermalsim.runtime.security import client_config, read_credential, to_zenoh
endpoint, root, cred_file, suffix, payload, n = sys.argv[1:7]
try:
    s = zenoh.open(to_zenoh(client_config(endpoint, read_credential(cred_file) if cred_file != "-" else None)))
except zenoh.ZError:
    print("refused", flush=True); sys.exit(3)
with s:
    for _ in range(int(n)):
        s.put(f"{root}/{suffix}", payload.encode()); time.sleep(0.05)
print("sent", flush=True)
"""


@pytest.mark.multiprocess
def test_router_and_services_as_separate_processes(tmp_path: Path) -> None:
    creds = issue_credentials(GRANTS)
    files = write_credentials(tmp_path / "secrets", creds)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    spec = {"grants": {k: g.__dict__ for k, g in GRANTS.items()}, "router_cred": str(files.per_service[ROUTER_USER]),
            "dictionary": str(files.dictionary), "endpoint": endpoint, "root": ROOT}
    router = subprocess.Popen([sys.executable, "-c", ROUTER_SCRIPT, json.dumps(spec)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert router.stdout is not None and router.stdout.readline().strip() == "listening"
        logger = open_rogue(endpoint, ROOT, creds["logger"])
        everything = logger.listen("**")
        time.sleep(0.3)

        def client(cred: str, suffix: str, payload: str, n: int = 20) -> subprocess.CompletedProcess:
            return subprocess.run([sys.executable, "-c", CLIENT_SCRIPT, endpoint, ROOT, cred, suffix, payload, str(n)],
                                  capture_output=True, text=True, timeout=60)

        assert client("-", "plant/rooms", "anonymous").stdout.strip() == "refused"
        assert client(str(files.per_service["controller"]), "plant/rooms", "forged").stdout.strip() == "sent"
        assert client(str(files.per_service["plant"]), "plant/rooms", "genuine").stdout.strip() == "sent"
        assert everything.wait_for(lambda s: any(p == b"genuine" for _, p in s))
        payloads = {p for _, p in everything.samples}
        assert b"forged" not in payloads and b"anonymous" not in payloads
        logger.close()
    finally:
        if router.stdin:
            router.stdin.close()
        router.wait(timeout=30)


def test_the_rogue_attacks_are_well_formed() -> None:
    """Each row of the table builds what it claims: the valid forgeries decode as the genuine
    type (so only ownership can stop them), the malformed ones are rejected by the codec."""
    from thermalsim.protocols import ProtocolError, decode, topic_type
    from thermalsim.protocols.limits import RunShape, limits_for
    day = RunFacts(RUN_ID, ("room1", "room2"), n_ticks=2880)
    limits = limits_for(RunShape(n_rooms=2, horizon_steps=144, n_ticks=day.n_ticks))
    valid = {"forged-control", "cold-rooms", "clock-stop", "flood"}
    for name, attack in ATTACKS.items():
        messages = list(attack(day))
        assert messages, name
        for suffix, payload in messages:
            if name in valid:
                decode(payload, topic_type(suffix), limits=limits)
            else:
                with pytest.raises(ProtocolError):
                    decode(payload, topic_type(suffix), limits=limits)
    spot = encode(SpotCommand(run_id=RUN_ID, tick=0, sim_time_s=0, source="spot-room1", room_id="room1",
                              fan_speed_m_s=0.0, heater_duty=0.0, mode="off"))
    assert decode(spot, SpotCommand).source == "spot-room1"
