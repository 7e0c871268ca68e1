"""Regenerate the checked-in Python code for ``birdie.proto``.

Run ``python -m birdie.bus.schemas.generate``; ``--check`` exits non-zero when the
checked-in files differ from what the pinned generator (grpcio-tools) produces.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

SCHEMA_DIR = Path(__file__).resolve().parent
PROTO_FILES = ("birdie.proto",)


def generate(out_dir: Path) -> list[Path]:
    """Run protoc (from grpcio-tools) on the schemas; return the generated files."""
    from grpc_tools import protoc

    out_dir.mkdir(parents=True, exist_ok=True)
    for name in PROTO_FILES:
        code = protoc.main(
            [
                "protoc",
                f"-I{SCHEMA_DIR}",
                f"--python_out={out_dir}",
                f"--pyi_out={out_dir}",
                str(SCHEMA_DIR / name),
            ]
        )
        if code != 0:
            raise RuntimeError(f"protoc failed on {name} with exit code {code}")
    return sorted(p for p in out_dir.iterdir() if p.name.endswith(("_pb2.py", "_pb2.pyi")))


def stale_files() -> list[str]:
    """Names of generated files that differ from a fresh generation (empty when current)."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh = generate(Path(tmp))
        return [
            p.name
            for p in fresh
            if not (SCHEMA_DIR / p.name).exists()
            or (SCHEMA_DIR / p.name).read_bytes() != p.read_bytes()
        ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--check", action="store_true", help="only compare, do not write")
    args = parser.parse_args()
    if args.check:
        stale = stale_files()
        if stale:
            print(f"generated schema code is stale: {', '.join(stale)}", file=sys.stderr)
            return 1
        return 0
    for path in generate(SCHEMA_DIR):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
