#!/usr/bin/env python
"""Peer comparison: Stable-Baselines3 SAC against saccl's TorchRL SAC, on the same env, in one run.

    python bench/bench_sb3.py                       # 20k env steps each, seed 0, scored on the fixed test set
    python bench/bench_sb3.py --steps 5000 --runs sb3,ours_sac

Three trainings, one after the other in this process, each with one torch thread and the same budget of
``--steps`` env steps:

* ``sb3``: ``stable_baselines3.SAC`` on ``RadSearchEnv`` (the default saccl observation: 3-step history,
  adaptive speed), with saccl's network sizes, batch, UTD (1 gradient step per env step), learning rates,
  gamma, tau, replay size, random warm-up, auto temperature starting at 1 and target entropy -|A|.
* ``ours_sac``: saccl's loop with the same algorithm: curriculum off, uniform replay (variant ``custom``),
  same env config. This is the like-for-like throughput comparison.
* ``ours_saccl``: saccl's default SACCL (curriculum + PER), the method users would train.

Reported per run: training wall time (evaluation and checkpoints excluded), env steps/s, updates/s, and the
deterministic policy's success on the test set (``--testset``, 100 cases). The throughput ratio is ours/SB3.
Stable-Baselines3 is a bench-only dependency (``pip install stable-baselines3``).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy  # noqa: E402
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401
from saccl.task.env import RadSearchEnv  # noqa: E402
from saccl.task.testset import load_testset  # noqa: E402
from saccl.training import make_config, train  # noqa: E402

RUNS = ("sb3", "ours_sac", "ours_saccl")
QUIET = EvalConfig(progress=False)


class SB3Policy:
    """An SB3 model as a saccl ``Policy`` (deterministic actions)."""

    def __init__(self, model) -> None:
        self.model = model

    def reset(self, seed: int | None) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float64)


def ours_overrides(args, out: Path, name: str, plain: bool) -> dict:
    over = {
        "scenario": args.scenario,
        "seed": args.seed,
        "out_dir": str(out),
        "run_name": name,
        "threads": 1,
        "max_env_steps": args.steps,
        "episodes": 10**9,
        "eval.every_episodes": 10**9,  # only the final validation (excluded from the timing)
        "eval.n_cases": 10,
        "eval.target_success": None,
        "checkpoint.every_episodes": 0,
        "replay.save_in_checkpoint": False,
        "log.tensorboard": False,
        "log.progress": False,
    }
    if plain:
        over.update({"variant": "custom", "curriculum.enabled": False, "replay.prioritized": False})
    return over


def run_ours(args, out: Path, name: str, plain: bool) -> dict:
    cfg = make_config(overrides=ours_overrides(args, out, name, plain))
    summary = train(cfg)
    t = summary["timing_this_session"]
    train_s = t["session_s"] - t["eval_s"] - t["checkpoint_s"]
    loaded = load_policy(out / name)
    score = evaluate(loaded, load_testset(args.testset), QUIET).summary()[0]
    return {
        "env_steps": summary["env_steps"],
        "updates": summary["updates"],
        "episodes": summary["episodes"],
        "train_s": train_s,
        "success_rate": score.success_rate,
        "mean_error_m": score.mean_error_m,
        "mean_steps": score.mean_steps,
        "config": {"sac": ours_cfg_summary(cfg)},
    }


def ours_cfg_summary(cfg) -> dict:
    return {
        "hidden_sizes": list(cfg.agent.hidden_sizes),
        "batch_size": cfg.sac.batch_size,
        "utd_ratio": cfg.sac.utd_ratio,
        "curriculum": cfg.curriculum.enabled,
        "prioritized": cfg.replay.prioritized,
    }


def run_sb3(args) -> dict:
    from stable_baselines3 import SAC

    cfg = make_config(overrides={"scenario": args.scenario})  # saccl's defaults, to copy from
    s = cfg.sac
    env = RadSearchEnv(args.scenario, config=cfg.env)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=s.actor_lr,
        buffer_size=cfg.replay.capacity,
        learning_starts=s.learning_starts,
        batch_size=s.batch_size,
        tau=s.tau,
        gamma=s.gamma,
        train_freq=1,
        gradient_steps=int(s.utd_ratio),
        ent_coef=f"auto_{s.alpha_init}",
        target_entropy="auto",
        policy_kwargs={"net_arch": list(cfg.agent.hidden_sizes), "activation_fn": torch.nn.ReLU},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    train_s = time.perf_counter() - t0
    score = evaluate(SB3Policy(model), load_testset(args.testset), QUIET, env_config=cfg.env).summary()[0]
    return {
        "env_steps": int(model.num_timesteps),
        "updates": int(model._n_updates),
        "episodes": int(model._episode_num),
        "train_s": train_s,
        "success_rate": score.success_rate,
        "mean_error_m": score.mean_error_m,
        "mean_steps": score.mean_steps,
    }


def main(argv: list[str] | None = None) -> int:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int_in(1), default=20_000, help="env steps per training (default 20000)")
    p.add_argument("--seed", type=int_in(0), default=0)
    p.add_argument("--scenario", default="fixed")
    p.add_argument("--testset", default="fixed", help="shipped test set name or file (default fixed)")
    p.add_argument("--runs", default=",".join(RUNS), help=f"comma-separated subset of {','.join(RUNS)}")
    p.add_argument("--out", type=Path, default=None, help="keep saccl's run dirs here (default: a temp dir)")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    args = p.parse_args(argv)
    from saccl.safeio import check_writable_dir

    for flag, folder in (("--out", args.out), ("--json", args.json.parent if args.json else None)):
        if folder is not None:  # before the runs, not after them
            check_writable_dir(folder, flag)
    runs = [r.strip() for r in args.runs.split(",") if r.strip()]
    bad = sorted(set(runs) - set(RUNS))
    if bad:
        p.error(f"unknown runs {bad}; valid: {', '.join(RUNS)}")
    torch.set_num_threads(1)

    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        for name in runs:
            print(f"== {name}: {args.steps} env steps, seed {args.seed}", flush=True)
            if name == "sb3":
                results[name] = run_sb3(args)
            else:
                results[name] = run_ours(args, out, f"bench_{name}_{args.seed}", plain=name == "ours_sac")
            r = results[name]
            print(
                f"   {r['train_s']:.0f} s, {r['env_steps'] / r['train_s']:.1f} env steps/s, "
                f"{r['updates'] / r['train_s']:.1f} updates/s; test success {r['success_rate']:.2f}",
                flush=True,
            )

    print(
        f"\n{args.steps} env steps each, seed {args.seed}, scenario {args.scenario}, test set {args.testset}"
    )
    print(
        "| run | episodes | updates | train wall (s) | env steps/s | updates/s | test success | mean error (m) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        print(
            f"| {name} | {r['episodes']} | {r['updates']} | {r['train_s']:.0f} | {r['env_steps'] / r['train_s']:.1f} "
            f"| {r['updates'] / r['train_s']:.1f} | {r['success_rate']:.2f} | {r['mean_error_m']:.2f} |"
        )
    if "sb3" in results:
        sb3 = results["sb3"]["env_steps"] / results["sb3"]["train_s"]
        for name in ("ours_sac", "ours_saccl"):
            if name in results:
                ours = results[name]["env_steps"] / results[name]["train_s"]
                print(f"throughput {name} / sb3: {ours / sb3:.2f}x")
    if args.json:
        args.json.write_text(
            json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "results": results}, indent=2)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
