"""``birdie keys``: the certificates of secure mode.

``birdie keys init DIR`` makes a CA and one certificate and key per identity: every node
of the launch files, the router's listener, ``operator`` and ``viewer``
(:mod:`birdie.bus.pki`). ``birdie keys check DIR`` checks each as the nodes do before
opening a session, and says which certificate is wrong and why.

``birdie rally --secure DIR`` and ``[launch] security = "mtls"`` use them.
"""

from __future__ import annotations

import argparse

from birdie.bus import pki


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie keys``."""
    sub = parser.add_subparsers(dest="action", required=True)
    init = sub.add_parser("init", help="make a CA and a certificate per identity in DIR")
    init.add_argument("dir", metavar="DIR")
    init.add_argument(
        "--identity",
        action="append",
        metavar="NAME",
        help="an identity to certify (repeatable; default: "
        + ", ".join(pki.DEFAULT_IDENTITIES)
        + ")",
    )
    init.add_argument("--days", type=int, default=pki.DEFAULT_DAYS, help="validity [days] (365)")
    init.add_argument("--force", action="store_true", help="replace an existing CA in DIR")
    check = sub.add_parser("check", help="check every certificate in DIR against its CA")
    check.add_argument("dir", metavar="DIR")


def run(args: argparse.Namespace) -> int:
    """Make or check the keys; errors are :class:`~birdie.bus.pki.CertificateError`."""
    if args.action == "init":
        identities = tuple(args.identity or pki.DEFAULT_IDENTITIES)
        written = pki.init_keys(args.dir, identities, days=args.days, force=args.force)
        print(
            f"keys: wrote {len(written)} files to {args.dir}: ca.pem and "
            f"{', '.join(identities)} (.pem certificate, .key PKCS#8 key, mode 0600)"
        )
        return 0
    names = pki.identities_in(args.dir)
    if not names:
        raise pki.CertificateError(f"{args.dir}: no NAME.pem certificates (run birdie keys init)")
    for name in names:
        cert = pki.check_identity(pki.IdentityFiles.in_dir(args.dir, name))
        print(f"{name}: ok (expires {cert.not_valid_after_utc:%Y-%m-%d})")
    return 0
