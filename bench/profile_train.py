#!/usr/bin/env python
"""Where training's wall time goes: a py-spy sampling profile of ``train()``, split into env, policy,
replay, update and the rest.

    python bench/profile_train.py                      # default SACCL on fixed, 3000 steady-state env steps
    python bench/profile_train.py --steps 1000 --set sac.batch_size=128

It runs ``train()`` in a child process under ``py-spy record`` (raw stack samples, 100 Hz), with the random
warm-up and ``learning_starts`` cut to one batch so that almost every sample is from the steady state (one
gradient step per env step at the default UTD), no checkpoints and one small final validation. Each sample is
put in one bucket by the call of the training loop it sits under:

| bucket | what |
|---|---|
| env: simulation | ``RadSearchEnv.step``/``reset``: MuJoCo, the heading controller, ray casts, radiation, observation |
| env: TorchRL wrapper | the rest of ``env.step``/``env.reset``: GymWrapper, transforms, tensordict building |
| policy | the actor's forward pass when acting |
| replay | ``rb.add``, ``rb.sample`` and the priority update |
| update | SAC loss, backward, Adam, target-net update |
| eval | the final validation episodes |
| checkpoint, setup | the final checkpoint; building envs, networks and the buffer |
| loop glue | ``step_mdp``, tensordict bookkeeping, logging, metrics, everything else |

py-spy (``pip install py-spy``) is a bench-only dependency.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]
BUCKETS = (
    "env: simulation",
    "env: TorchRL wrapper",
    "waiting for the collector",
    "policy",
    "replay",
    "update",
    "eval",
    "checkpoint",
    "setup",
    "loop glue",
)


def classify(frames: list[str]) -> str | None:
    """The bucket of one stack (root first, py-spy's ``qualname (file:line)`` frames), or None if the
    sample is not inside ``train()`` (imports, start-up)."""
    top = next((i for i, f in enumerate(frames) if f.startswith("train (") and "training/loop.py" in f), None)
    if top is None:
        return None
    names = [f.split(" (")[0] for f in frames[top + 1 :]]
    if not names:
        return "loop glue"
    if names[0] == "build" or names[0].startswith("_") and names[0].endswith("__init__"):
        return "setup"
    if names[0].endswith(".run"):  # the step loop of _Loop, _ProcessLoop or _RayLoop
        names = names[1:]
    names = [n for n in names if n not in ("_Loop.after_episode", "_Loop.finish", "_Loop.read_validations")]
    if not names:
        return "loop glue"
    head = names[0]
    if head in ("_Loop.learn", "_Loop.update"):
        inner = ";".join(names[:4])
        return "replay" if ("sample" in inner or "update_priorities" in inner) else "update"
    if head in ("_Loop.validate", "ValidatorProcess.next"):
        return "eval"
    if head == "_Loop.checkpoint":
        return "checkpoint"
    if head.startswith("CollectorProcess.") or head.startswith("RayEpisodeCollector."):
        return "waiting for the collector"
    if head in ("EnvBase.step", "EnvBase.reset") or head.startswith(("TransformedEnv.", "GymWrapper.")):
        return (
            "env: simulation" if any(n.startswith("RadSearchEnv.") for n in names) else "env: TorchRL wrapper"
        )
    if (
        "ReplayBuffer" in head
        or "replay_buffers" in frames[top + 1]
        or head == "_maybe_delay_init.<locals>.wrapper"
    ):
        return "replay"
    if head == "Module._wrapped_call_impl":  # the loop's only direct module call: actor(td)
        return "policy"
    return "loop glue"


def parse_raw(path: Path) -> Counter:
    counts: Counter = Counter()
    for line in path.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        if not stack:
            continue
        bucket = classify(stack.split(";"))
        if bucket is not None:
            counts[bucket] += int(n)
    return counts


CHILD = """
import sys, torch
sys.path.insert(0, {root!r})
from saccl.config import parse_overrides
from saccl.training import make_config, train
over = {{
    "out_dir": {out!r}, "run_name": "profile", "threads": 1, "episodes": 10**9,
    "sac.random_steps": 256, "sac.learning_starts": 256, "max_env_steps": {steps},
    "eval.every_episodes": 10**9, "eval.n_cases": 5, "eval.target_success": None,
    "checkpoint.every_episodes": 0, "replay.save_in_checkpoint": False,
    "log.tensorboard": False, "log.progress": False,
}}
over.update(parse_overrides({sets!r}))
train(make_config(overrides=over))
"""


def main(argv: list[str] | None = None) -> int:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--steps", type=int_in(1), default=3000, help="env steps to profile after 256 warm-up steps"
    )
    p.add_argument("--rate", type=int_in(1), default=100, help="py-spy samples per second")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config overrides")
    p.add_argument("--raw", type=Path, default=None, help="keep py-spy's raw samples in this file")
    args = p.parse_args(argv)
    spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(spy).exists():
        p.error("py-spy not found; pip install py-spy")
    with tempfile.TemporaryDirectory() as tmp:
        raw = args.raw or Path(tmp) / "profile.txt"
        code = CHILD.format(root=str(ROOT), out=tmp, steps=256 + args.steps, sets=args.set)
        cmd = [
            spy,
            "record",
            "--format",
            "raw",
            "-r",
            str(args.rate),
            "-o",
            str(raw),
            "--",
            sys.executable,
            "-c",
            code,
        ]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        counts = parse_raw(raw)
    total = sum(counts.values())
    print(
        f"py-spy profile of train(): {args.steps} steady-state env steps, {total} samples at {args.rate} Hz"
    )
    loop = sum(v for k, v in counts.items() if k not in ("eval", "checkpoint", "setup"))
    print("| bucket | share of train() | share of the step loop (eval, checkpoint, setup left out) |")
    print("|---|---|---|")
    for b in BUCKETS:
        n = counts.get(b, 0)
        in_loop = "" if b in ("eval", "checkpoint", "setup") else f"{100.0 * n / max(loop, 1):.1f}%"
        print(f"| {b} | {100.0 * n / max(total, 1):.1f}% | {in_loop} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
