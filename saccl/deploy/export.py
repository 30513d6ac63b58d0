"""Export a trained policy as a searcher bundle (``saccl.deploy.bundle``): the torch side.

``export(policy, out)``:

1. reads the policy (a shipped name, a run directory or a ``policy.pt``; checked by checksum);
2. writes its deterministic action (``saccl.agents.sac.deterministic_module``) as ONNX with
   ``torch.onnx.export`` (the torch.export-based exporter; opset from torch), batch size free;
3. records ``episodes`` cases of a test set with the torch actor in the env (``saccl.deploy.parity``);
4. writes ``searcher.json``: the observation, speed rule and belief settings from the policy's own saved
   config, the units, the source policy with its sha256, the date, the commit and the files' checksums;
5. checks parity through onnxruntime. It overwrites only an earlier export.

Needs the ``export`` extra (onnx, onnxscript, onnxruntime) beside the base install.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from saccl.config import ConfigError, to_dict
from saccl.deploy.bundle import BUNDLE_FORMAT, file_entry, sha256_bytes, write_spec
from saccl.deploy.parity import PARITY_FORMAT, ParityReport, check_parity
from saccl.deploy.site import site_to_dict

__all__ = ["export", "record_parity"]

UNITS = {
    "pose_xy_m": "m, site frame: x in [0, W], y in [0, H]",
    "heading_rad": "rad, counter-clockwise from +x",
    "reading_cpm": "counts per minute over the site's dwell_s",
    "ranges_m": "m, n_ranges rays at 2 pi k / n_ranges from the heading, counter-clockwise",
    "action": "unit direction in the site frame, from the actor's output in [-1, 1]^2",
    "speed_m_s": "m/s, the speed rule on the reading",
}


def _policy_file(policy: str) -> Path:
    from saccl.paths import shipped_policy

    path = Path(policy)
    if not path.exists() and shipped_policy(policy) is not None:
        path = shipped_policy(policy)
    if path.is_dir():
        path = path / "policy.pt"
    if not path.is_file():
        raise ConfigError(f"{policy!r} is neither a shipped policy nor a policy file or run directory")
    return path


def _onnx_bytes(module: Any, obs_dim: int) -> bytes:
    import torch

    logging.getLogger("torch.onnx").setLevel(logging.ERROR)  # torchvision-op notices, not ours
    with io.BytesIO() as f:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), warnings.catch_warnings():  # the exporter's progress lines
            warnings.simplefilter("ignore", FutureWarning)  # torch.export's own pytree deprecation notice
            program = torch.onnx.export(
                module,
                (torch.zeros(1, obs_dim),),
                input_names=["observation"],
                output_names=["action"],
                dynamic_shapes={"observation": {0: torch.export.Dim("batch")}},
                dynamo=True,
                verbose=False,
            )
        program.save(f)
        return f.getvalue()


def record_parity(policy_file: Path, testset: str, episodes: int) -> dict[str, Any]:
    """Run the first ``episodes`` cases of ``testset`` with the torch actor (evaluation's protocol: the
    case's seed, the deterministic action) and record what a robot would have measured (module docstring
    of ``saccl.deploy.parity``)."""
    from saccl.estimation.filter import SiteMap
    from saccl.evaluation.policy_file import read_policy
    from saccl.evaluation.protocol import TorchActorPolicy, make_env
    from saccl.task.testset import load_testset

    trained = read_policy(policy_file)
    policy = TorchActorPolicy(trained.actor)
    env = make_env(trained.env)
    cases = load_testset(testset).cases[:episodes]
    out = []
    for entry in cases:
        policy.reset(entry.seed)
        obs, info = env.reset(seed=entry.seed, options={"case": entry.case})
        steps: dict[str, list] = {
            k: []
            for k in (
                "pose",
                "detector_xy",
                "reading_cpm",
                "ranges_m",
                "observation",
                "action",
                "estimate_xy_m",
            )
        }
        done = False
        while not done:
            action = np.clip(np.asarray(policy.act(obs), dtype=np.float64), -1.0, 1.0).astype(np.float32)
            est = info.get("estimate")
            steps["pose"].append([float(v) for v in info["pose"]])
            steps["detector_xy"].append([float(v) for v in info["detector_xy"]])
            steps["reading_cpm"].append(float(info["reading_cpm"]))
            steps["ranges_m"].append([float(v) for v in info["ranges_m"]])
            steps["observation"].append([float(v) for v in obs])
            steps["action"].append([float(v) for v in action])
            steps["estimate_xy_m"].append(None if est is None else [float(v) for v in est.mean_xy])
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        out.append(
            {
                "case_id": entry.id,
                "site": site_to_dict(SiteMap.from_case(entry.case)),
                "estimator_seed": env.estimator_seed,
                "success": bool(terminated),
                "steps": steps,
            }
        )
    env.close()
    return {"format": PARITY_FORMAT, "testset": testset, "episodes": out}


def export(policy: str, out: str | Path, *, testset: str = "fixed", episodes: int = 3) -> ParityReport:
    """Write the bundle of ``policy`` to ``out`` (module docstring); the parity report of the result.

    Raises:
        ConfigError / CheckpointError: the policy cannot be read, or ``out`` exists and is not an empty
            folder or an earlier export (nothing else is overwritten).
    """
    from saccl.agents.sac import deterministic_module
    from saccl.evaluation.policy_file import read_policy
    from saccl.provenance import machine_description, source_commit
    from saccl.safeio import check_writable_dir

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not (out / "searcher.json").exists():
        raise ConfigError(
            "exists and is not an earlier export; choose an empty or new folder", source=str(out)
        )
    check_writable_dir(out, "export folder")
    path = _policy_file(policy)
    trained = read_policy(path)  # checks the checksum
    env_cfg = trained.env
    obs_dim = env_cfg.observation.size()
    module = deterministic_module(trained.actor)
    actor_onnx = _onnx_bytes(module, obs_dim)
    parity = json.dumps(record_parity(path, testset, episodes), allow_nan=False).encode()
    out.mkdir(parents=True, exist_ok=True)
    for name, blob in (("actor.onnx", actor_onnx), ("parity.json", parity)):
        tmp = out / f".{name}.tmp"
        tmp.write_bytes(blob)
        tmp.replace(out / name)
    spec = {
        "format": BUNDLE_FORMAT,
        "observation": to_dict(env_cfg.observation),
        "speed": to_dict(env_cfg.speed),
        "control_period_s": float(env_cfg.control_period_s),
        "observation_dim": obs_dim,
        "action_dim": 2,
        "onnx": {
            "input": "observation",
            "output": "action",
            "input_shape": ["batch", obs_dim],
            "dtype": "float32",
        },
        "units": UNITS,
        "source": {
            "policy": policy,
            "file": path.name,
            "sha256": sha256_bytes(path.read_bytes()),
            "variant": trained.config.get("variant"),
            "scenario": trained.config.get("scenario"),
        },
        "exported": {
            "date": datetime.date.today().isoformat(),
            "commit": source_commit(),
            "machine": machine_description(),
            "parity_testset": testset,
        },
        "files": {"actor.onnx": file_entry(actor_onnx), "parity.json": file_entry(parity)},
    }
    write_spec(out, spec)
    return check_parity(out)
