"""Export a trained policy as a searcher bundle (``saccl.deploy.bundle``): the torch side.

``export(policy, out)``:

1. reads the policy (a shipped name, a run directory or a ``policy.pt``; checked by checksum);
2. writes its deterministic action (``saccl.agents.sac.deterministic_module``) as ONNX with
   ``torch.onnx.export`` (the torch.export-based exporter; opset from torch), batch size free;
3. records ``episodes`` cases of a test set with the torch actor in the env (``saccl.deploy.parity``);
4. writes ``searcher.json``: the observation, speed rule and belief settings from the policy's own saved
   config, the units, the source policy with its sha256, the date, the commit and the files' checksums;
5. checks parity through onnxruntime, records the verdict in the spec, and only then moves the bundle to
   ``out`` (which may hold an earlier export, replaced whole).

Needs the ``export`` extra (onnx, onnxscript, onnxruntime) beside the base install.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import logging
import shutil
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from saccl.config import ConfigError, to_dict
from saccl.deploy.bundle import BUNDLE_FORMAT, SLIDE_FORMAT, file_entry, sha256_bytes, write_spec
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
                "speed_m_s",
                "speed_tier",
                "estimate",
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
            steps["estimate"].append(
                None
                if est is None
                else {
                    "mean_xy_m": [float(v) for v in est.mean_xy],
                    "region_95": [float(v) for v in est.region_axes()],
                    "intensity_cpm": float(est.intensity_cpm),
                }
            )
            obs, _, terminated, truncated, info = env.step(action)
            steps["speed_m_s"].append(float(info["speed_m_s"]))  # the rule's speed for this action
            steps["speed_tier"].append(int(info["speed_tier"]))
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

    The bundle is built in a hidden sibling folder and moved to ``out`` only once its parity check has
    passed, so a failed export leaves an earlier one at ``out`` as it was.

    Raises:
        ConfigError / CheckpointError: the policy or the test set cannot be read; ``out`` is a file, or a
            folder that holds something other than an earlier export; parity fails.
    """
    from saccl.agents.sac import deterministic_module
    from saccl.evaluation.policy_file import read_policy
    from saccl.provenance import machine_description, source_commit
    from saccl.safeio import check_writable_dir
    from saccl.task.testset import load_testset

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError("exists and is not a folder", source=str(out))
    if out.is_dir() and any(out.iterdir()) and not (out / "searcher.json").exists():
        raise ConfigError(
            "exists and is not an earlier export; choose an empty or new folder", source=str(out)
        )
    check_writable_dir(out, "export folder")
    load_testset(testset)  # before the slow part: a wrong name fails here
    path = _policy_file(policy)
    trained = read_policy(path)  # checks the checksum
    env_cfg = trained.env
    if env_cfg.observation.found or env_cfg.declare:  # the searcher takes no finds and no declaration yet
        raise ConfigError(
            "a searcher of several sources (env.observation.found, env.declare) cannot be exported yet",
            source=str(path),
        )
    obs_dim = env_cfg.observation.size()
    try:
        module = deterministic_module(trained.actor)
    except ValueError as err:
        raise ConfigError(str(err), source=str(path)) from None
    actor_onnx = _onnx_bytes(module, obs_dim)
    parity = json.dumps(record_parity(path, testset, episodes), allow_nan=False).encode()
    spec = {
        "format": SLIDE_FORMAT if env_cfg.slide.clearance_m > 0 else BUNDLE_FORMAT,
        "observation": to_dict(env_cfg.observation),
        "speed": to_dict(env_cfg.speed),
        "slide": to_dict(env_cfg.slide),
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
        },
        "files": {"actor.onnx": file_entry(actor_onnx), "parity.json": file_entry(parity)},
    }
    stage = out.parent / f".{out.name}.export-tmp"
    shutil.rmtree(stage, ignore_errors=True)  # left by a killed export
    stage.mkdir(parents=True)
    try:
        (stage / "actor.onnx").write_bytes(actor_onnx)
        (stage / "parity.json").write_bytes(parity)
        write_spec(stage, spec)
        report = check_parity(stage)
        if not report.passed:
            raise ConfigError(f"{report.line()}; nothing was written", source=str(out))
        write_spec(stage, {**spec, "parity": {"testset": testset, **report.summary()}})
        old = out.parent / f".{out.name}.export-old"
        if out.exists():
            out.rename(old)
        stage.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return report
