"""Who may do what on one run's bus, derived from the run's declarations, and the run's
security material on disk (docs/security.md).

Pure derivations (no I/O):

* ``run_shape`` / ``wire_limits``: the run's dimensions and the codec's wire limits
  (``thermalsim.protocols.limits``) - every receiver decodes and every publisher encodes with
  them;
* ``grants_for``: one ``Grant`` per service from its declaration (``RunGraph.access_suffixes``):
  it may put on its outputs and subscribe to its inputs and the clock, hold the liveliness
  token ``alive/<name>`` and watch ``alive/*``; nothing else (the router denies by default);
* ``topic_byte_limits``: the largest valid payload of every topic of the run, for the router's
  size filters;
* ``run_router_config`` / ``service_client_config``: the coordinator's router and a service's
  client session, authenticated (``transport/auth/usrpwd``), access-controlled, with size
  filters and, if asked for, TLS.

I/O at the edge: ``prepare_run_access`` writes a fresh password per service (and the router's
dictionary) into ``<out>/<run>.secrets/`` (0700, files 0600) plus, with TLS, a run CA and router
certificate; ``RunAccess.remove`` deletes it all when the run ends.
"""
from __future__ import annotations

import ipaddress
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from thermalsim.protocols.limits import RunShape, WireLimits, limits_for
from thermalsim.protocols.topics import Topics
from thermalsim.runtime.certificates import TlsFiles, make_tls_files, tls_files_in
from thermalsim.runtime.declare import COORDINATOR, COORDINATOR_OUTPUTS
from thermalsim.runtime.graph import RunGraph
from thermalsim.runtime.security import (
    ROUTER_USER, Credential, CredentialFiles, Grant, access_control, client_config, issue_credentials,
    router_config, service_grant, size_filters, write_credentials,
)
from thermalsim.scenario import TICK_S, TICKS_PER_DAY, Scenario

#: the router reassembles no message larger than this many times the run's largest payload
#: (``transport/link/rx/max_message_size``), and never less than MIN_ROUTER_MESSAGE_BYTES
ROUTER_MESSAGE_FACTOR = 2
MIN_ROUTER_MESSAGE_BYTES = 1 << 20


def run_shape(sc: Scenario) -> RunShape:
    """The dimensions that bound a run's messages: rooms, the controller's horizon, ticks."""
    return RunShape(n_rooms=len(sc.rooms), horizon_steps=sc.horizon_steps, n_ticks=sc.n_ticks, tick_s=TICK_S,
                    day_samples=TICKS_PER_DAY)


def wire_limits(sc: Scenario) -> WireLimits:
    """The codec's limits for a run (cached per shape by ``limits_for``)."""
    return limits_for(run_shape(sc))


def grants_for(graph: RunGraph) -> dict[str, Grant]:
    """One grant per service of the run (the coordinator is the router: it needs none)."""
    return {name: service_grant(name, table["publish"], table["subscribe"])
            for name, table in graph.access_suffixes().items() if name != COORDINATOR}


def topic_byte_limits(graph: RunGraph, limits: WireLimits) -> dict[str, int]:
    """Run-relative topic -> largest payload [bytes] a valid message on it can have."""
    outputs = [*graph.outputs.items(), *((o.topic, o) for o in COORDINATOR_OUTPUTS)]
    return {topic: limits.for_type(o.message.SCHEMA_NAME).max_payload_bytes for topic, o in outputs}


def router_max_message_bytes(limits: WireLimits) -> int:
    return max(MIN_ROUTER_MESSAGE_BYTES, ROUTER_MESSAGE_FACTOR * limits.max_payload_bytes)


def run_router_config(graph: RunGraph, run_id: str, listen: str, *, router: Credential, dictionary_file: Path,
                      limits: WireLimits, tls: TlsFiles | None) -> dict[str, Any]:
    """The coordinator's router for a run: only the run's users, each only its grant."""
    root = Topics(run_id).root
    return router_config([listen], router=router, dictionary_file=dictionary_file,
                         acl=access_control(root, grants_for(graph)), tls=tls,
                         size_limits=size_filters(root, topic_byte_limits(graph, limits)),
                         max_message_bytes=router_max_message_bytes(limits))


def service_client_config(endpoint: str, credential: Credential, ca_certificate: Path | None) -> dict[str, Any]:
    """A service's session: a client of the run's router, authenticated as the service."""
    return client_config(endpoint, credential, ca_certificate=ca_certificate)


def _unspecified(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_unspecified
    except ValueError:
        return False


def endpoints(host: str, port: int, tls: bool) -> tuple[str, str]:
    """(where the router listens, where the run's own services connect). A router listening on
    every interface (0.0.0.0, ::) is reached over loopback by the services the launcher starts."""
    proto = "tls" if tls else "tcp"
    fmt = (lambda h: f"[{h}]" if ":" in h else h)
    connect_host = ("::1" if ":" in host else "127.0.0.1") if _unspecified(host) else host
    return f"{proto}/{fmt(host)}:{port}", f"{proto}/{fmt(connect_host)}:{port}"


def certificate_hosts(host: str) -> list[str]:
    """Names the router certificate must carry: the listen host (unless it is 0.0.0.0 / ::)
    and loopback, which the launcher's own services use."""
    names = [] if _unspecified(host) else [host]
    return list(dict.fromkeys([*names, "127.0.0.1", "::1", "localhost"]))


@dataclass(frozen=True)
class RunAccess:
    """One run's credentials (and TLS material) on disk; delete with ``remove`` at the end."""

    folder: Path
    credentials: CredentialFiles
    tls: TlsFiles | None

    def credential_file(self, name: str) -> Path:
        return Path(self.credentials.per_service[name])

    @property
    def router_credential_file(self) -> Path:
        return self.credential_file(ROUTER_USER)

    @property
    def dictionary_file(self) -> Path:
        return Path(self.credentials.dictionary)

    def remove(self) -> None:
        """Delete the secrets (the router is gone: they open nothing any more)."""
        shutil.rmtree(self.folder, ignore_errors=True)


def prepare_run_access(folder: str | Path, services: Iterable[str], *,
                       tls_hosts: Iterable[str] | None = None) -> RunAccess:
    """Fresh credentials for ``services`` (and the router) in ``folder`` (a stale folder of a
    run that was killed is replaced), plus a run CA and router certificate if ``tls_hosts``."""
    out = Path(folder)
    if out.exists():
        shutil.rmtree(out)
    files = write_credentials(out, issue_credentials(services))
    tls = make_tls_files(out / "tls", list(tls_hosts)) if tls_hosts is not None else None
    return RunAccess(out, files, tls)


__all__ = ["run_shape", "wire_limits", "grants_for", "topic_byte_limits", "run_router_config",
           "service_client_config", "endpoints", "certificate_hosts", "RunAccess", "prepare_run_access",
           "tls_files_in", "Grant"]
