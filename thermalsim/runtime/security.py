"""Who may do what on a run's bus: per-run credentials, the router's access control, TLS.

Zenoh's own mechanisms do the enforcing (docs/security.md):

* **authentication** ``transport/auth/usrpwd``: the router holds a dictionary of
  ``user:password`` lines and refuses a session without a listed pair ("Unable to connect");
* **access control** ``access_control`` with ``default_permission: "deny"``: each service's
  user may put only on the keys it owns and declare subscribers only on the keys it reads; a
  put on any other key is dropped by the router without an error (so tests check that nothing
  arrives, not that something raises);
* **size filters** ``low_pass_filter``: a put larger than its topic's declared maximum
  (``thermalsim.protocols.limits``) is dropped by the router before any receiver sees it;
* **TLS** for a router that listens on anything but loopback.

Everything here is pure except ``write_credentials`` / ``read_credential`` (files) and
``to_zenoh`` (builds a ``zenoh.Config``). Phase B derives the ``Grant`` table from the service
declarations; here it is an argument.
"""
from __future__ import annotations

import copy
import ipaddress
import json
import os
import secrets
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from thermalsim.outputs import ensure_dir
from thermalsim.runtime.certificates import TlsFiles, write_private

#: the user name of the router's own session (the coordinator)
ROUTER_USER = "coordinator"
#: bytes of randomness per password (secrets.token_urlsafe: ~1.3 characters per byte)
PASSWORD_BYTES = 32


class SecurityConfigError(ValueError):
    """A security setting is unusable; names the file or setting (exit code 2, bad input)."""

    def __init__(self, where: str, reason: str):
        self.where = where
        self.reason = reason
        super().__init__(f"{where}: {reason}")


# -- credentials ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Credential:
    """A Zenoh user name and password. The password never appears in ``repr``."""

    user: str
    password: str = field(repr=False)

    def __post_init__(self) -> None:
        for part, text in (("user", self.user), ("password", self.password)):
            if not text or any(c in text for c in ":\n\r") or text != text.strip():
                raise SecurityConfigError(f"credential of {self.user!r}", f"{part} must be non-empty, without ':', "
                                                                         "line breaks or surrounding spaces")


def issue_credentials(services: Iterable[str]) -> dict[str, Credential]:
    """A fresh random password (``secrets``) for each service and for the router."""
    names = [ROUTER_USER, *services]
    if len(set(names)) != len(names):
        raise SecurityConfigError("services", f"duplicate or reserved service name in {names[1:]}")
    return {n: Credential(n, secrets.token_urlsafe(PASSWORD_BYTES)) for n in names}


@dataclass(frozen=True)
class CredentialFiles:
    folder: Path                       # 0700
    dictionary: Path                   # the router's user:password lines, 0600
    per_service: Mapping[str, Path]    # one credential per service, 0600 each


def write_credentials(folder: str | Path, credentials: Mapping[str, Credential]) -> CredentialFiles:
    """Write the router's dictionary and one file per service into ``folder`` (made 0700)."""
    out = ensure_dir(folder)
    os.chmod(out, 0o700)
    users = [c for name, c in sorted(credentials.items()) if name != ROUTER_USER]
    dictionary = write_private(out / "users.txt", "".join(f"{c.user}:{c.password}\n" for c in users).encode())
    per_service = {name: write_private(out / f"{name}.json", json.dumps({"user": c.user, "password": c.password}).encode())
                   for name, c in sorted(credentials.items())}
    return CredentialFiles(out, dictionary, per_service)


def read_credential(path: str | Path) -> Credential:
    """A service's credential file; refused if others than its owner may read it (like ssh)."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise SecurityConfigError(str(p), f"mode {stat.S_IMODE(mode):04o}: a credential file must be readable "
                                              "by its owner only (chmod 600)")
        data = json.loads(p.read_text())
    except OSError as exc:
        raise SecurityConfigError(str(p), f"cannot read the credential file: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise SecurityConfigError(str(p), f"line {exc.lineno}: not a credential file ({exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("user"), str) or not isinstance(data.get("password"), str):
        raise SecurityConfigError(str(p), "expected {\"user\": ..., \"password\": ...}")
    return Credential(data["user"], data["password"])


# -- what each service may do ---------------------------------------------------------------------

@dataclass(frozen=True)
class Grant:
    """What one service may do, as key expressions relative to the run's root
    (``thermalsim/<run_id>/``): the topics it publishes and subscribes to, the queryables it
    serves and queries, its own liveliness token and the tokens it watches."""

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    serve: tuple[str, ...] = ()
    query: tuple[str, ...] = ()
    liveliness_token: str | None = None
    watch_liveliness: tuple[str, ...] = ()


def service_grant(name: str, publish: Iterable[str], subscribe: Iterable[str], *,
                  serve: Iterable[str] = (), query: Iterable[str] = ()) -> Grant:
    """The usual grant of a run's service: its topics, plus its own token ``alive/<name>``
    and watching every service's token ``alive/*`` (the start-up handshake)."""
    return Grant(tuple(publish), tuple(subscribe), tuple(serve), tuple(query), f"alive/{name}", ("alive/*",))


def _keys(root: str, suffixes: Iterable[str]) -> list[str]:
    out = []
    for s in suffixes:
        if not s or s.startswith("/") or s.endswith("/") or "//" in s or any(c in s for c in "#?$ "):
            raise SecurityConfigError("grant", f"invalid key expression {s!r}")
        out.append(f"{root}/{s}")
    return out


def _rule(rule_id: str, flows: list[str], messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys}


def access_control(root: str, grants: Mapping[str, Grant]) -> dict[str, Any]:
    """Zenoh ``access_control`` for a run: deny by default, allow each user its grant.

    The direction of each rule, seen from the router: *ingress* is what a client sends (its
    puts, its declarations, its queries and replies), *egress* what the router forwards to it.
    So a publisher needs ``put`` ingress on its keys; a subscriber needs ``declare_subscriber``
    ingress and ``put`` egress. A publisher must also be told of every subscriber whose key
    expression intersects its keys, ``thermalsim/<run>/**`` (the logger's) included: a declared
    publisher that has not heard of a matching subscriber does not send at all (measured with
    zenoh 1.10: the put is lost silently). ACL rules match by *inclusion*, so that
    ``declare_subscriber`` egress rule covers the whole run root; it tells a service only which
    keys others listen to, never a value.
    """
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for user, g in sorted(grants.items()):
        mine: list[dict[str, Any]] = []
        if g.publish:
            keys = _keys(root, g.publish)
            mine += [_rule(f"{user}/publish", ["ingress"], ["put"], keys),
                     _rule(f"{user}/publish-interest", ["egress"], ["declare_subscriber"], [f"{root}/**"])]
        if g.subscribe:
            keys = _keys(root, g.subscribe)
            mine += [_rule(f"{user}/subscribe", ["ingress"], ["declare_subscriber"], keys),
                     _rule(f"{user}/receive", ["egress"], ["put"], keys)]
        if g.serve:
            keys = _keys(root, g.serve)
            mine += [_rule(f"{user}/serve", ["ingress"], ["declare_queryable", "reply"], keys),
                     _rule(f"{user}/serve-queries", ["egress"], ["query"], keys)]
        if g.query:
            keys = _keys(root, g.query)
            mine += [_rule(f"{user}/query", ["ingress"], ["query"], keys),
                     _rule(f"{user}/query-replies", ["egress"], ["reply"], keys),
                     _rule(f"{user}/query-interest", ["egress"], ["declare_queryable"], [f"{root}/**"])]
        if g.liveliness_token:
            mine.append(_rule(f"{user}/token", ["ingress"], ["liveliness_token"], _keys(root, [g.liveliness_token])))
        if g.watch_liveliness:
            keys = _keys(root, g.watch_liveliness)
            mine += [_rule(f"{user}/watch", ["ingress"], ["declare_liveliness_subscriber", "liveliness_query"], keys),
                     _rule(f"{user}/watch-tokens", ["egress"], ["liveliness_token", "reply"], keys)]
        if not mine:
            continue            # a user with nothing granted: default deny covers it
        rules += mine
        subjects.append({"id": f"user/{user}", "usernames": [user]})
        policies.append({"id": f"policy/{user}", "rules": [r["id"] for r in mine], "subjects": [f"user/{user}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def size_filters(root: str, max_bytes_by_topic: Mapping[str, int]) -> list[dict[str, Any]]:
    """Zenoh ``low_pass_filter`` entries: a put larger than its topic's maximum is dropped at
    the router. ``max_bytes_by_topic``: run-relative key expression -> bytes (payload
    included, inclusive)."""
    out = []
    for i, (suffix, limit) in enumerate(sorted(max_bytes_by_topic.items())):
        if limit < 1:
            raise SecurityConfigError("size limits", f"{suffix}: limit must be >= 1 byte, got {limit}")
        out.append({"id": f"size/{i}", "flows": ["ingress"], "messages": ["put"],
                    "key_exprs": _keys(root, [suffix]), "size_limit": int(limit)})
    return out


# -- endpoints and TLS ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Endpoint:
    protocol: str
    host: str
    port: int

    @property
    def loopback(self) -> bool:
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.protocol}/{host}:{self.port}"


def parse_endpoint(text: str) -> Endpoint:
    """``tcp/127.0.0.1:7447``, ``tls/[::1]:7447``, ``tls/router.example.org:7447``."""
    proto, sep, rest = text.partition("/")
    host, colon, port = rest.rpartition(":")
    if not sep or not colon or proto not in ("tcp", "tls", "quic", "udp", "ws") or not port.isdigit():
        raise SecurityConfigError(f"endpoint {text!r}", "expected <protocol>/<host>:<port>, e.g. tcp/127.0.0.1:7447")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host or not 0 < int(port) < 65536:
        raise SecurityConfigError(f"endpoint {text!r}", "missing host or port out of range")
    return Endpoint(proto, host, int(port))


def check_listen_endpoints(endpoints: Iterable[str], tls: TlsFiles | bool | None) -> list[Endpoint]:
    """Loopback may be plain TCP; anything else must be ``tls/`` (or ``quic/``) with TLS files.
    ``tls``: the files, or True when they are about to be made (a launcher checks first)."""
    out = []
    for text in endpoints:
        ep = parse_endpoint(text)
        if ep.protocol in ("tls", "quic") and not tls:
            raise SecurityConfigError(f"endpoint {text}", "a tls/ or quic/ endpoint needs a certificate and key")
        if not ep.loopback and ep.protocol not in ("tls", "quic"):
            raise SecurityConfigError(f"endpoint {text}", f"{ep.host} is not loopback: listen on tls/{ep.host}:{ep.port} "
                                                          "with a certificate (docs/security.md)")
        out.append(ep)
    if not out:
        raise SecurityConfigError("listen endpoints", "at least one is needed")
    return out


# -- configurations -------------------------------------------------------------------------------

def _base(mode: str) -> dict[str, Any]:
    return {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "adminspace": {"enabled": False}}


def router_config(listen: Iterable[str], *, router: Credential, dictionary_file: str | Path,
                  acl: Mapping[str, Any], tls: TlsFiles | None = None,
                  size_limits: list[dict[str, Any]] | None = None,
                  max_message_bytes: int | None = None) -> dict[str, Any]:
    """The run's router (the coordinator's session): authenticated, access-controlled.

    ``max_message_bytes``: the largest message the router reassembles from a link
    (``transport/link/rx/max_message_size``); larger ones are dropped before they cost memory.
    """
    endpoints = [str(e) for e in check_listen_endpoints(list(listen), tls)]
    conf = _base("router")
    conf["listen"] = {"endpoints": endpoints}
    conf["connect"] = {"endpoints": []}
    link: dict[str, Any] = {}
    if tls is not None:
        link["tls"] = {"listen_certificate": str(tls.certificate), "listen_private_key": str(tls.private_key),
                       "root_ca_certificate": str(tls.ca_certificate)}
    if max_message_bytes is not None:
        link["rx"] = {"max_message_size": int(max_message_bytes)}
    conf["transport"] = {"auth": {"usrpwd": {"user": router.user, "password": router.password,
                                             "dictionary_file": str(dictionary_file)}}}
    if link:
        conf["transport"]["link"] = link
    conf["access_control"] = dict(acl)
    if size_limits:
        conf["low_pass_filter"] = list(size_limits)
    return conf


def client_config(endpoint: str, credential: Credential | None, *, ca_certificate: str | Path | None = None) -> dict[str, Any]:
    """A service's session: a client of the run's router, authenticated as its service."""
    ep = parse_endpoint(endpoint)
    if ep.protocol in ("tls", "quic") and ca_certificate is None:
        raise SecurityConfigError(f"endpoint {endpoint}", "a tls/ endpoint needs the run's CA certificate")
    conf = _base("client")
    conf["connect"] = {"endpoints": [endpoint]}
    conf["listen"] = {"endpoints": []}
    transport: dict[str, Any] = {}
    if credential is not None:
        transport["auth"] = {"usrpwd": {"user": credential.user, "password": credential.password}}
    if ca_certificate is not None:
        transport["link"] = {"tls": {"root_ca_certificate": str(ca_certificate)}}
    if transport:
        conf["transport"] = transport
    return conf


def redacted(conf: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of a configuration safe to log: every password replaced."""
    out = copy.deepcopy(dict(conf))
    usrpwd = out.get("transport", {}).get("auth", {}).get("usrpwd")
    if isinstance(usrpwd, dict) and "password" in usrpwd:
        usrpwd["password"] = "<redacted>"
    return out


def to_zenoh(conf: Mapping[str, Any]) -> Any:
    """A ``zenoh.Config`` from one of the dictionaries above."""
    import zenoh
    try:
        return zenoh.Config.from_json5(json.dumps(conf))
    except Exception as exc:  # zenoh reports a bad configuration as ZError
        raise SecurityConfigError("zenoh configuration", f"{exc}".splitlines()[0][:300]) from None
