"""A private certificate authority and a router certificate, for a Zenoh router that listens on
anything but loopback (docs/security.md).

``make_tls_files(folder, hosts)`` writes ``ca.pem`` (give it to every client), ``router.pem`` and
``router-key.pem`` (the router's; the key file is 0600). The router certificate names every
host and IP address clients will connect to (Zenoh verifies the name on connect). EC P-256
keys, SHA-256 signatures, from the ``cryptography`` package. Use your site's own CA instead
when you have one: the router configuration only needs the three paths.
"""
from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from thermalsim.outputs import OutputError, ensure_dir, write_bytes


@dataclass(frozen=True)
class TlsFiles:
    """Paths of a router's TLS material."""

    ca_certificate: Path          # the root CA: clients verify the router with it
    certificate: Path             # the router's certificate (chain to the CA)
    private_key: Path             # the router's private key (0600)


@dataclass(frozen=True)
class Authority:
    cert_pem: bytes
    key_pem: bytes


def _name(common_name: str):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.x509.oid import NameOID
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "ThermalSim run")])


def make_authority(common_name: str = "ThermalSim run CA", *, days: int = 30,
                   now: dt.datetime | None = None) -> Authority:
    """A self-signed CA certificate and its key (PEM)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    now = now or dt.datetime.now(dt.timezone.utc)
    key = ec.generate_private_key(ec.SECP256R1())
    name = _name(common_name)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return Authority(cert.public_bytes(serialization.Encoding.PEM), _key_pem(key))


def _key_pem(key) -> bytes:  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives import serialization
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def make_leaf(authority: Authority, hosts: Iterable[str], *, common_name: str = "thermalsim-router",
              days: int = 30, now: dt.datetime | None = None) -> tuple[bytes, bytes]:
    """A server certificate signed by ``authority`` for the given host names and IP addresses."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    now = now or dt.datetime.now(dt.timezone.utc)
    ca_cert = x509.load_pem_x509_certificate(authority.cert_pem)
    ca_key = serialization.load_pem_private_key(authority.key_pem, password=None)
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    if not names:
        raise ValueError("a router certificate needs at least one host name or IP address")
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(_name(common_name)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))  # type: ignore[arg-type]
    return cert.public_bytes(serialization.Encoding.PEM), _key_pem(key)


def write_private(path: Path, data: bytes) -> Path:
    """Write a secret file readable by its owner only (created 0600, never wider)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.fchmod(fd, 0o600)          # an existing file keeps its mode through O_CREAT
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        raise OutputError(path, exc.strerror or str(exc)) from None
    return path


def make_tls_files(folder: str | Path, hosts: Iterable[str], *, days: int = 30) -> TlsFiles:
    """A fresh CA and router certificate for ``hosts``, written into ``folder`` (0700)."""
    out = ensure_dir(folder)
    os.chmod(out, 0o700)
    authority = make_authority(days=days)
    cert, key = make_leaf(authority, list(hosts), days=days)
    ca_path = write_bytes(out / "ca.pem", authority.cert_pem)
    write_bytes(out / "router.pem", cert + authority.cert_pem)
    write_private(out / "router-key.pem", key)
    # the CA key is not kept: nothing else will ever be signed by this run's CA
    return TlsFiles(ca_path, out / "router.pem", out / "router-key.pem")


def tls_files_in(folder: str | Path) -> TlsFiles:
    """The files ``make_tls_files`` wrote into ``folder``; ``FileNotFoundError`` names a missing one."""
    out = Path(folder)
    files = TlsFiles(out / "ca.pem", out / "router.pem", out / "router-key.pem")
    for p in (files.ca_certificate, files.certificate, files.private_key):
        if not p.is_file():
            raise FileNotFoundError(2, "TLS file missing", str(p))
    return files
