"""Store a ``ContextualGaussianPolicy`` as a ``birdie.Policy`` protobuf message, .json or .npz.

All three hold the same fields as the message (see ``bus/schemas/birdie.proto``): the
feature map (W already divided by the bandwidth, phases, normalization, bias flag), M as
(feature_dim, theta_dim) row-major, the lower-triangular Cholesky factor L of Σ, θ₀, and
the provenance (name, version, γ, algorithm, stamp, iteration, last episode id). A stored
policy loads back with a "full" covariance parameterization unless told otherwise; its
distribution is identical. Provenance fields a file lacks (iteration, last episode id) load
as 0, so a hand-made or older policy file without them still loads.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from birdie.bus.schemas import birdie_pb2
from birdie.learning.errors import LearningError, PolicyFormatError
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo

#: Tag written into .json and .npz files.
FORMAT = "birdie.Policy/1"
SUFFIXES = (".json", ".npz", ".pb")


def _fields(policy: ContextualGaussianPolicy) -> dict:
    features = policy.features
    return {
        "format": FORMAT,
        "name": policy.info.name,
        "version": int(policy.info.version),
        "gamma": float(policy.info.gamma),
        "algorithm": policy.info.algorithm,
        "stamp_ns": int(policy.info.stamp_ns),
        "iteration": int(policy.info.iteration),
        "last_episode_id": int(policy.info.last_episode_id),
        "theta_dim": policy.theta_dim,
        "features": {
            "input_dim": features.input_dim,
            "n_features": features.n_features,
            "weights": features.weights,
            "phases": features.phases,
            "offset": features.offset,
            "scale": features.scale,
            "bandwidth": features.bandwidth,
            "append_bias": features.append_bias,
        },
        "mean_weights": policy.mean_weights,
        "covariance_cholesky": policy.cholesky,
        "theta_offset": policy.theta_offset,
    }


def _build(fields: dict, covariance_type: str) -> ContextualGaussianPolicy:
    try:
        feature_fields = fields["features"]
        input_dim = int(feature_fields["input_dim"])
        n_features = int(feature_fields["n_features"])
        theta_dim = int(fields["theta_dim"])
        features = RandomFourierFeatures(
            weights=np.asarray(feature_fields["weights"], dtype=float).reshape(
                n_features, input_dim
            ),
            phases=np.asarray(feature_fields["phases"], dtype=float),
            offset=np.asarray(feature_fields["offset"], dtype=float),
            scale=np.asarray(feature_fields["scale"], dtype=float),
            bandwidth=float(feature_fields["bandwidth"]),
            append_bias=bool(feature_fields["append_bias"]),
        )
        info = PolicyInfo(
            name=str(fields["name"]),
            version=int(fields["version"]),
            gamma=float(fields["gamma"]),
            algorithm=str(fields["algorithm"]),
            stamp_ns=int(fields["stamp_ns"]),
            iteration=int(fields.get("iteration", 0)),
            last_episode_id=int(fields.get("last_episode_id", 0)),
        )
        return ContextualGaussianPolicy(
            features=features,
            mean_weights=np.asarray(fields["mean_weights"], dtype=float).reshape(
                features.feature_dim, theta_dim
            ),
            cholesky=np.asarray(fields["covariance_cholesky"], dtype=float).reshape(
                theta_dim, theta_dim
            ),
            theta_offset=np.asarray(fields["theta_offset"], dtype=float).reshape(theta_dim),
            covariance_type=covariance_type,
            info=info,
        )
    except (KeyError, ValueError, TypeError, LearningError) as exc:
        raise PolicyFormatError(f"malformed stored policy: {exc}") from exc


def policy_to_proto(policy: ContextualGaussianPolicy) -> birdie_pb2.Policy:
    """The policy as a ``birdie.Policy`` message."""
    fields = _fields(policy)
    feature_fields = fields["features"]
    message = birdie_pb2.Policy(
        stamp_ns=fields["stamp_ns"],
        version=fields["version"],
        name=fields["name"],
        theta_dim=fields["theta_dim"],
        gamma=fields["gamma"],
        algorithm=fields["algorithm"],
        iteration=fields["iteration"],
        last_episode_id=fields["last_episode_id"],
    )
    message.features.input_dim = feature_fields["input_dim"]
    message.features.n_features = feature_fields["n_features"]
    message.features.weights.extend(feature_fields["weights"].ravel().tolist())
    message.features.phases.extend(feature_fields["phases"].tolist())
    message.features.offset.extend(feature_fields["offset"].tolist())
    message.features.scale.extend(feature_fields["scale"].tolist())
    message.features.bandwidth = feature_fields["bandwidth"]
    message.features.append_bias = feature_fields["append_bias"]
    message.mean_weights.extend(fields["mean_weights"].ravel().tolist())
    message.covariance_cholesky.extend(fields["covariance_cholesky"].ravel().tolist())
    message.theta_offset.extend(fields["theta_offset"].tolist())
    return message


def policy_from_proto(
    message: birdie_pb2.Policy, *, covariance_type: str = "full"
) -> ContextualGaussianPolicy:
    """The policy in a ``birdie.Policy`` message; raises PolicyFormatError if inconsistent."""
    if not isinstance(message, birdie_pb2.Policy):
        raise PolicyFormatError(f"expected a birdie.Policy message, got {type(message).__name__}")
    if not message.HasField("features"):
        raise PolicyFormatError("birdie.Policy message has no `features` (FeatureMap)")
    f = message.features
    fields = {
        "name": message.name,
        "version": message.version,
        "gamma": message.gamma,
        "algorithm": message.algorithm,
        "stamp_ns": message.stamp_ns,
        "iteration": message.iteration,
        "last_episode_id": message.last_episode_id,
        "theta_dim": message.theta_dim,
        "features": {
            "input_dim": f.input_dim,
            "n_features": f.n_features,
            "weights": list(f.weights),
            "phases": list(f.phases),
            "offset": list(f.offset),
            "scale": list(f.scale),
            "bandwidth": f.bandwidth,
            "append_bias": f.append_bias,
        },
        "mean_weights": list(message.mean_weights),
        "covariance_cholesky": list(message.covariance_cholesky),
        "theta_offset": list(message.theta_offset),
    }
    return _build(fields, covariance_type)


def save_policy(policy: ContextualGaussianPolicy, path: str | Path) -> Path:
    """Write the policy to `path`: .json (plain numbers), .npz (arrays) or .pb (the message)."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in SUFFIXES:
        raise PolicyFormatError(f"policy file must end in one of {SUFFIXES}, got {target.name!r}")
    fields = _fields(policy)
    if suffix == ".pb":
        target.write_bytes(policy_to_proto(policy).SerializeToString())
    elif suffix == ".json":
        target.write_text(json.dumps(_plain(fields), indent=1) + "\n", encoding="utf-8")
    else:
        flat = {k: v for k, v in fields.items() if k != "features"}
        flat.update({f"features.{k}": v for k, v in fields["features"].items()})
        np.savez(target, **{k: np.asarray(v) for k, v in flat.items()})
    return target


def load_policy(path: str | Path, *, covariance_type: str = "full") -> ContextualGaussianPolicy:
    """Read a policy written by `save_policy`; raises PolicyFormatError if malformed."""
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix not in SUFFIXES:
        raise PolicyFormatError(f"policy file must end in one of {SUFFIXES}, got {source.name!r}")
    if suffix == ".pb":
        message = birdie_pb2.Policy()
        message.ParseFromString(source.read_bytes())
        return policy_from_proto(message, covariance_type=covariance_type)
    if suffix == ".json":
        fields = json.loads(source.read_text(encoding="utf-8"))
    else:
        with np.load(source, allow_pickle=False) as archive:
            flat = {k: archive[k] for k in archive.files}
        fields = {k: v for k, v in flat.items() if not k.startswith("features.")}
        fields["features"] = {k[9:]: v for k, v in flat.items() if k.startswith("features.")}
        fields = {
            k: (v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v)
            for k, v in fields.items()
        }
    if fields.get("format") != FORMAT:
        raise PolicyFormatError(
            f"{source.name}: not a {FORMAT} file (format={fields.get('format')!r})"
        )
    return _build(fields, covariance_type)


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value
