"""Secure mode's certificates: what `birdie keys init` writes, and the checks that refuse
expired, foreign, mismatched and misnamed certificates before Zenoh sees them."""

from __future__ import annotations

import datetime as dt
import shutil
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from birdie.bus import pki
from birdie.bus.pki import CertificateError, IdentityFiles, check_identity, init_keys
from tests.conftest import run_birdie


@pytest.fixture(scope="module")
def keys_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("keys")
    init_keys(directory, ("controller", "viewer", "router"))
    return directory


def test_init_writes_a_ca_and_a_loopback_certificate_per_identity(keys_dir: Path) -> None:
    """Each identity's certificate has CN = its name, SAN IP:127.0.0.1 and DNS:localhost,
    EKU server and client auth, is signed by ca.pem, and its key is PKCS#8, private to the
    owner; the CA is a CA and the leaves are not."""
    ca = x509.load_pem_x509_certificate((keys_dir / "ca.pem").read_bytes())
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in ("controller", "viewer", "router"):
        cert = x509.load_pem_x509_certificate((keys_dir / f"{name}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        cert.verify_directly_issued_by(ca)
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert san.get_values_for_type(x509.DNSName) == ["localhost"]
        assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert set(eku) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        key_file = keys_dir / f"{name}.key"
        assert key_file.read_text().startswith("-----BEGIN PRIVATE KEY-----")
        assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        assert check_identity(IdentityFiles.in_dir(keys_dir, name)).serial_number == (
            cert.serial_number
        )
    assert pki.identities_in(keys_dir) == ("controller", "router", "viewer")


def test_init_refuses_to_replace_a_ca(keys_dir: Path) -> None:
    """A second init in the same directory would orphan every certificate: refused."""
    with pytest.raises(CertificateError, match="pass --force"):
        init_keys(keys_dir, ("viewer",))


def test_expired_and_not_yet_valid_certificates_are_refused(tmp_path: Path) -> None:
    """A certificate outside its validity is refused, naming the file and the date."""
    init_keys(tmp_path, ("viewer",), days=1, now=dt.datetime(2020, 1, 1, tzinfo=dt.UTC))
    files = IdentityFiles.in_dir(tmp_path, "viewer")
    with pytest.raises(CertificateError, match=r"ca\.pem: expired on 2020-01-01"):
        check_identity(files)
    with pytest.raises(CertificateError, match="not valid before 2019-12-31"):
        check_identity(files, now=dt.datetime(2019, 6, 1, tzinfo=dt.UTC))
    check_identity(files, now=dt.datetime(2020, 1, 1, 12, tzinfo=dt.UTC))


def test_a_certificate_of_another_ca_is_refused(keys_dir: Path, tmp_path: Path) -> None:
    """The viewer certificate of a second `keys init` does not chain to the first CA."""
    init_keys(tmp_path / "other", ("viewer",))
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    shutil.copy(keys_dir / "ca.pem", mixed / "ca.pem")
    for suffix in (".pem", ".key"):
        shutil.copy(tmp_path / "other" / f"viewer{suffix}", mixed / f"viewer{suffix}")
    with pytest.raises(CertificateError, match=r"viewer\.pem: not signed by the CA"):
        check_identity(IdentityFiles.in_dir(mixed, "viewer"))


def test_a_key_of_another_identity_and_a_wrong_cn_are_refused(
    keys_dir: Path, tmp_path: Path
) -> None:
    """A key that is not the certificate's is refused, and so is a certificate whose CN is
    not the identity it is filed as (access control reads the CN)."""
    for name in ("ca.pem", "viewer.pem", "controller.key"):
        shutil.copy(keys_dir / name, tmp_path / name)
    (tmp_path / "viewer.key").write_bytes((keys_dir / "controller.key").read_bytes())
    with pytest.raises(CertificateError, match=r"viewer\.key: does not match"):
        check_identity(IdentityFiles.in_dir(tmp_path, "viewer"))
    shutil.copy(keys_dir / "viewer.pem", tmp_path / "controller.pem")
    (tmp_path / "controller.key").write_bytes((keys_dir / "viewer.key").read_bytes())
    with pytest.raises(CertificateError, match=r"CN is \['viewer'\], expected \['controller'\]"):
        check_identity(IdentityFiles.in_dir(tmp_path, "controller"))


def test_a_key_not_in_pkcs8_is_refused(keys_dir: Path, tmp_path: Path) -> None:
    """rustls reads PKCS#8: the same key in the traditional EC format is refused."""
    for name in ("ca.pem", "viewer.pem"):
        shutil.copy(keys_dir / name, tmp_path / name)
    key = serialization.load_pem_private_key((keys_dir / "viewer.key").read_bytes(), None)
    traditional = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.TraditionalOpenSSL,
        serialization.NoEncryption(),
    )
    (tmp_path / "viewer.key").write_bytes(traditional)
    with pytest.raises(CertificateError, match="not a PKCS#8"):
        check_identity(IdentityFiles.in_dir(tmp_path, "viewer"))


def test_keys_cli_init_and_check(tmp_path: Path) -> None:
    """`birdie keys init DIR` certifies the launch files' nodes, the router, operator and
    viewer; `birdie keys check DIR` passes them and names a broken one."""
    made = run_birdie("keys", "init", str(tmp_path / "k"), timeout=60)
    assert made.returncode == 0, made.stderr
    assert set(pki.identities_in(tmp_path / "k")) == set(pki.DEFAULT_IDENTITIES)
    assert {"operator", "viewer", "router", "controller", "wam", "learner"} <= set(
        pki.DEFAULT_IDENTITIES
    )
    checked = run_birdie("keys", "check", str(tmp_path / "k"), timeout=60)
    assert checked.returncode == 0 and "viewer: ok" in checked.stdout, checked.stderr
    (tmp_path / "k" / "wam.key").write_bytes((tmp_path / "k" / "learner.key").read_bytes())
    broken = run_birdie("keys", "check", str(tmp_path / "k"), timeout=60)
    assert broken.returncode == 1 and "wam.key: does not match" in broken.stderr
