"""A hitting policy on disk with the stroke it was made for and where it came from.

``policy.json`` is a ``birdie.learning`` policy file (``ContextualGaussianPolicy.save``) with
one more key, ``provenance``: the algorithm, γ, rollouts, seed, reward hash and, under
``stroke``, the stroke ProMP's file (stored beside it), its SHA-256 and the stroke timing the
policy's θ is a via-point for (``duration_s``, ``hit_phase``). The controller loads the
policy part as any policy file; ``birdie rally --policy`` reads the provenance to give the
controller the same stroke, and refuses a file whose stroke is missing or altered before any
process starts (:func:`check_policy_file`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from birdie.control.errors import ControlError
from birdie.control.policy import CONTEXT_DIM, THETA_DIM
from birdie.control.promp import ProMP
from birdie.harness.errors import HarnessError
from birdie.learning.errors import LearningError
from birdie.learning.policy import ContextualGaussianPolicy


class PolicyFileError(HarnessError):
    """A policy file is missing, unreadable, or does not fit the controller or its stroke."""


@dataclass(frozen=True)
class PolicyFile:
    """A loaded policy file: the policy, its stroke ProMP (None: the controller's default
    stroke), the stroke timing (None: the controller's defaults) and the provenance dict."""

    policy: ContextualGaussianPolicy
    promp: ProMP | None
    stroke_timing: tuple[float, float] | None
    provenance: dict[str, Any]
    stroke_path: Path | None


def save_policy_file(
    path: str | Path,
    policy: ContextualGaussianPolicy,
    promp: ProMP,
    *,
    duration_s: float,
    hit_phase: float,
    provenance: dict[str, Any],
) -> Path:
    """Write ``path`` (.json) and its stroke (``<stem>_stroke.npz`` beside it); returns path."""
    target = Path(path)
    if target.suffix != ".json":
        raise PolicyFileError(f"a policy file with its stroke must end in .json, got {target.name}")
    stroke = target.with_name(f"{target.stem}_stroke.npz")
    promp.save(stroke)
    policy.save(target)
    fields = json.loads(target.read_text(encoding="utf-8"))
    fields["provenance"] = {
        **provenance,
        "stroke": {
            "file": stroke.name,
            "sha256": _sha256(stroke),
            "duration_s": float(duration_s),
            "hit_phase": float(hit_phase),
        },
    }
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(json.dumps(fields, indent=1) + "\n", encoding="utf-8")
    tmp.replace(target)
    return target


def load_policy_file(path: str | Path) -> PolicyFile:
    """Read a policy file (with or without a stroke); raises PolicyFileError saying what is
    wrong: missing, unreadable, not a hitting policy (context 6 → θ 14), or its stroke file
    missing or changed since it was written."""
    source = Path(path)
    if not source.is_file():
        raise PolicyFileError(f"policy file {source} does not exist")
    try:
        policy = ContextualGaussianPolicy.load(source)
    except (LearningError, OSError, ValueError) as error:
        raise PolicyFileError(f"cannot read policy file {source}: {error}") from error
    if policy.features.input_dim != CONTEXT_DIM or policy.theta_dim != THETA_DIM:
        raise PolicyFileError(
            f"{source}: a hitting policy maps contexts of {CONTEXT_DIM} to θ of {THETA_DIM},"
            f" got {policy.features.input_dim} → {policy.theta_dim}"
        )
    provenance: dict[str, Any] = {}
    if source.suffix == ".json":
        provenance = dict(json.loads(source.read_text(encoding="utf-8")).get("provenance", {}))
    stroke = provenance.get("stroke")
    if not stroke:
        return PolicyFile(policy, None, None, provenance, None)
    stroke_path = source.with_name(str(stroke["file"]))
    if not stroke_path.is_file():
        raise PolicyFileError(f"{source}: its stroke file {stroke_path} does not exist")
    if _sha256(stroke_path) != stroke["sha256"]:
        raise PolicyFileError(
            f"{source}: its stroke file {stroke_path} changed since the policy was written"
            " (SHA-256 mismatch)"
        )
    try:
        promp = ProMP.load(stroke_path)
    except ControlError as error:
        raise PolicyFileError(f"{source}: {error}") from error
    timing = (float(stroke["duration_s"]), float(stroke["hit_phase"]))
    return PolicyFile(policy, promp, timing, provenance, stroke_path)


def check_policy_file(path: str | Path) -> PolicyFile:
    """:func:`load_policy_file`, for checks before a launch (same errors)."""
    return load_policy_file(path)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
