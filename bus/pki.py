"""Certificates for secure mode: a CA, one certificate and key per identity, and their checks.

``birdie keys init DIR`` writes, with :func:`init_keys`::

    DIR/ca.pem               the certificate authority (its key stays in DIR/ca.key)
    DIR/NAME.pem, NAME.key   one per identity: CN = NAME, SAN DNS:localhost and
                             IP:127.0.0.1, EKU serverAuth + clientAuth, ECDSA P-256 key
                             in PKCS#8 (what rustls, under Zenoh's TLS link, reads)

Zenoh's TLS link (rustls) reports a bad certificate only in Zenoh's own log, as a link that
does not come up. So :func:`check_identity` checks what rustls would refuse before a
session opens, and names the file and the reason: expiry, the chain to DIR's CA, the key
matching the certificate, the CN and the EKU.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from birdie.bus import keys
from birdie.bus.errors import BusConfigError

CA_NAME = "ca"
ROUTER_IDENTITY = "router"
RECORDER_IDENTITY = "recorder"
#: Identities of the nodes the launch files start (the recorder node runs as ``recorder``).
NODE_IDENTITIES = (
    "simrig", "tracker", "estimator", "controller", "wam", "learner", RECORDER_IDENTITY,
)  # fmt: skip
#: People and tools that join a secure bus from outside the launch.
TOOL_IDENTITIES = ("operator", "viewer")
#: Everything ``birdie keys init`` makes a certificate for, the router's listener included.
DEFAULT_IDENTITIES = (*NODE_IDENTITIES, *TOOL_IDENTITIES, ROUTER_IDENTITY)
DEFAULT_DAYS = 365
LOOPBACK_IP = ipaddress.ip_address("127.0.0.1")
_EKU = (ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH)


class CertificateError(BusConfigError):
    """A certificate or key of secure mode that Zenoh's TLS would refuse (names the file)."""


@dataclass(frozen=True, kw_only=True)
class IdentityFiles:
    """The files of one identity in a keys directory.

    ca: the CA certificate (PEM) every peer trusts.
    certificate: the identity's certificate (PEM). key: its private key (PKCS#8 PEM).
    """

    name: str
    ca: Path
    certificate: Path
    key: Path

    @classmethod
    def in_dir(cls, directory: str | os.PathLike[str], name: str) -> IdentityFiles:
        """The paths of identity ``name`` in ``directory`` (not checked)."""
        base = Path(directory).expanduser().resolve()
        return cls(
            name=name, ca=base / f"{CA_NAME}.pem", certificate=base / f"{name}.pem",
            key=base / f"{name}.key",
        )  # fmt: skip


def _check_name(name: str) -> str:
    try:
        keys.node_liveliness(name)
    except ValueError as exc:
        raise CertificateError(f"identity {name!r}: {exc}") from exc
    if name == CA_NAME:
        raise CertificateError(f"identity {name!r} is reserved for the certificate authority")
    return name


def _write(path: Path, data: bytes, *, private: bool) -> None:
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    fd = os.open(path, flags, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as file:
        file.write(data)


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )  # fmt: skip


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "birdie"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def init_keys(
    directory: str | os.PathLike[str],
    identities: Iterable[str] = DEFAULT_IDENTITIES,
    *,
    days: int = DEFAULT_DAYS,
    force: bool = False,
    now: dt.datetime | None = None,
) -> tuple[Path, ...]:
    """Write a new CA and one certificate and key per identity into ``directory``.

    days: validity of every certificate [days], >= 1. force: replace an existing CA (every
    certificate it signed stops being trusted). now: the start of validity (tests).
    Returns the paths written.
    """
    names = [_check_name(name) for name in identities]
    if len(set(names)) != len(names):
        raise CertificateError(f"identities must be unique, got {names}")
    if days < 1:
        raise CertificateError(f"`days` must be >= 1, got {days}")
    base = Path(directory).expanduser()
    ca_pem = base / f"{CA_NAME}.pem"
    if ca_pem.exists() and not force:
        raise CertificateError(
            f"{ca_pem} exists: a new CA would invalidate every certificate it signed "
            "(pass --force to replace it)"
        )
    base.mkdir(parents=True, exist_ok=True)
    start = (now or dt.datetime.now(dt.UTC)) - dt.timedelta(minutes=5)
    end = start + dt.timedelta(days=days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = (
        x509.CertificateBuilder()
        .subject_name(_name("birdie CA"))
        .issuer_name(_name("birdie CA"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=False,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), False)
        .sign(ca_key, hashes.SHA256())
    )
    written = [ca_pem, base / f"{CA_NAME}.key"]
    _write(written[0], ca_cert.public_bytes(serialization.Encoding.PEM), private=False)
    _write(written[1], _pem_key(ca_key), private=True)
    ca_ski = ca_cert.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(name))
            .issuer_name(ca_cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.SubjectAlternativeName(
                    [x509.DNSName("localhost"), x509.IPAddress(LOOPBACK_IP)]
                ),
                critical=False,
            )
            .add_extension(x509.ExtendedKeyUsage(list(_EKU)), critical=False)
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski), False
            )
            .sign(ca_key, hashes.SHA256())
        )
        files = IdentityFiles.in_dir(base, name)
        _write(files.certificate, cert.public_bytes(serialization.Encoding.PEM), private=False)
        _write(files.key, _pem_key(key), private=True)
        written += [files.certificate, files.key]
    return tuple(written)


def _load_cert(path: Path, what: str) -> x509.Certificate:
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except OSError as exc:
        raise CertificateError(f"{what} {path}: cannot read it: {exc.strerror}") from exc
    except ValueError as exc:
        raise CertificateError(f"{what} {path}: not a PEM certificate: {exc}") from exc


def _check_validity(cert: x509.Certificate, path: Path, now: dt.datetime) -> None:
    if now < cert.not_valid_before_utc:
        raise CertificateError(
            f"{path}: not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC"
        )
    if now > cert.not_valid_after_utc:
        raise CertificateError(f"{path}: expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC")


def check_identity(files: IdentityFiles, *, now: dt.datetime | None = None) -> x509.Certificate:
    """Check identity files as Zenoh's TLS will use them; return the certificate.

    Raises CertificateError naming the file and the reason: unreadable, expired or not yet
    valid, not signed by the CA in ``files.ca``, a key that does not match, a CN other
    than the identity, an EKU without serverAuth and clientAuth, a key not in PKCS#8, or
    no SAN for 127.0.0.1.
    """
    moment = now or dt.datetime.now(dt.UTC)
    ca = _load_cert(files.ca, "CA certificate")
    _check_validity(ca, files.ca, moment)
    cert = _load_cert(files.certificate, f"certificate of {files.name!r}")
    _check_validity(cert, files.certificate, moment)
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature) as exc:
        raise CertificateError(
            f"{files.certificate}: not signed by the CA {files.ca} ({exc or 'bad signature'})"
        ) from exc
    try:
        text = files.key.read_bytes()
    except OSError as exc:
        raise CertificateError(f"key {files.key}: cannot read it: {exc.strerror}") from exc
    if b"-----BEGIN PRIVATE KEY-----" not in text:
        raise CertificateError(f"{files.key}: not a PKCS#8 PEM key (BEGIN PRIVATE KEY)")
    try:
        key = serialization.load_pem_private_key(text, password=None)
    except (ValueError, TypeError) as exc:
        raise CertificateError(f"{files.key}: cannot load the key: {exc}") from exc
    if key.public_key().public_bytes(
        serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
    ) != cert.public_key().public_bytes(
        serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
    ):
        raise CertificateError(f"{files.key}: does not match the certificate {files.certificate}")
    names = [a.value for a in cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)]
    if names != [files.name]:
        raise CertificateError(
            f"{files.certificate}: CN is {names}, expected [{files.name!r}] (access control "
            "identifies a peer by its certificate's CN)"
        )
    try:
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound as exc:
        raise CertificateError(f"{files.certificate}: no {exc.oid._name} extension") from exc
    missing = [oid._name for oid in _EKU if oid not in eku]
    if missing:
        raise CertificateError(f"{files.certificate}: EKU lacks {', '.join(missing)}")
    if LOOPBACK_IP not in san.get_values_for_type(x509.IPAddress):
        raise CertificateError(f"{files.certificate}: SAN lacks IP:{LOOPBACK_IP}")
    return cert


def identities_in(directory: str | os.PathLike[str]) -> tuple[str, ...]:
    """The identities with a certificate in ``directory`` (every ``NAME.pem`` but the CA's)."""
    base = Path(directory).expanduser()
    return tuple(sorted(p.stem for p in base.glob("*.pem") if p.stem != CA_NAME))
