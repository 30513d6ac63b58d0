#!/usr/bin/env python
"""Training speed: SAC updates/s, env steps/s while training, and wall time per 1000 episodes.

    python bench/bench_train.py                          # default config (saccl, fixed), 1 and 2 threads
    python bench/bench_train.py --hidden 128 --batch 128 --threads 1
    python bench/bench_train.py --variant sac_lstm --train-steps 0

Three measurements per thread count:

1. ``update``: one gradient step as training does it (sample + ``learner.update`` + priority update),
   on a buffer filled with real observations, averaged over ``--updates`` steps after a warm-up;
2. ``step``: one env step while acting (actor forward + TorchRL env step + replay add);
3. ``train``: ``train()`` itself for ``--train-steps`` env steps (updates from step 1, UTD as configured),
   giving env steps/s and updates/s while training, and the wall time per 1000 episodes at
   ``--episode-len`` steps per episode (the run's own mean episode length is printed too).

The machine is shared: repeat, and compare only numbers from the same call.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import saccl  # noqa: E402, F401 - first: it drops a MUJOCO_GL that mujoco (imported by torchrl) rejects

# isort: split

import torch  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp  # noqa: E402

from saccl.agents import find_lstm, make_actor, make_learner  # noqa: E402
from saccl.agents.replay import EPISODE_KEY, make_replay_buffer, update_priorities  # noqa: E402
from saccl.config import override, parse_overrides  # noqa: E402
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401
from saccl.training import make_config, make_env, train  # noqa: E402


def parse_args() -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="fixed")
    p.add_argument("--variant", default="saccl")
    p.add_argument(
        "--hidden", type=int_in(1), default=None, help="width of both hidden layers (default: config)"
    )
    p.add_argument("--batch", type=int_in(1), default=None, help="batch size (default: config)")
    p.add_argument(
        "--utd", type=float_in(0.0, 1e12), default=None, help="updates per env step (default: config)"
    )
    p.add_argument("--threads", type=int_in(1), nargs="+", default=[1, 2])
    p.add_argument("--updates", type=int_in(1), default=200, help="timed gradient steps")
    p.add_argument("--env-steps", type=int_in(1), default=500, help="timed env steps")
    p.add_argument(
        "--train-steps", type=int_in(0), default=1500, help="env steps of the train() measurement (0: skip)"
    )
    p.add_argument(
        "--episode-len",
        type=float_in(0.0, 1e12),
        default=100.0,
        help="steps per episode for 'per 1000 episodes'",
    )
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", type=Path, help="also write the results here")
    return p.parse_args()


def build_cfg(args: argparse.Namespace, threads: int, **extra):
    over = parse_overrides(args.overrides)
    over.update({"scenario": args.scenario, "threads": threads, **extra})
    if args.hidden is not None:
        over["agent.hidden_sizes"] = [args.hidden, args.hidden]
    if args.batch is not None:
        over["sac.batch_size"] = args.batch
    if args.utd is not None:
        over["sac.utd_ratio"] = args.utd
    return make_config(overrides=over, variant=args.variant)


def bench_components(cfg, n_updates: int, n_steps: int) -> dict[str, float]:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(0)
    env = make_env(cfg.scenario, cfg.env, seed=0)
    obs_spec, act_spec = env.observation_spec["observation"], env.action_spec
    actor = make_actor(cfg.agent, obs_spec, act_spec)
    lstm = find_lstm(actor)
    if lstm is not None:
        env.append_transform(lstm.make_tensordict_primer())
    learner = make_learner(cfg.agent, cfg.sac, actor, obs_spec, act_spec)
    rb = make_replay_buffer(
        cfg.replay,
        cfg.sac.batch_size,
        slice_len=cfg.agent.lstm_slice_len if lstm else None,
        generator=torch.Generator().manual_seed(0),
    )
    keys = ["observation", "action", "is_init", EPISODE_KEY] + [
        ("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")
    ]
    if lstm is not None:
        keys += [
            "recurrent_state_h",
            "recurrent_state_c",
            ("next", "recurrent_state_h"),
            ("next", "recurrent_state_c"),
            ("next", "is_init"),
        ]

    # env steps while acting (actor + env + replay add)
    td, episode, t_env = env.reset(), 0, []
    fill = max(n_steps, 4 * cfg.sac.batch_size)
    for i in range(fill):
        t0 = time.perf_counter()
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = env.step(actor(td))
        td.set(EPISODE_KEY, torch.tensor(episode))
        rb.add(td.select(*keys))
        if bool(td["next", "done"]):
            td, episode = env.reset(), episode + 1
        else:
            td = step_mdp(td)
        if i >= 20:
            t_env.append(time.perf_counter() - t0)

    def one_update() -> None:
        batch = rb.sample()
        learner.update(batch)
        update_priorities(rb, batch)

    t0 = time.perf_counter()
    for _ in range(3):
        one_update()
    warmup = time.perf_counter() - t0
    times = []
    for _ in range(n_updates):
        t0 = time.perf_counter()
        one_update()
        times.append(time.perf_counter() - t0)
    return {
        "update_ms_median": 1e3 * statistics.median(times),
        "update_ms_mean": 1e3 * statistics.fmean(times),
        "updates_per_s": 1.0 / statistics.fmean(times),
        "warmup_s": warmup,
        "env_step_ms_median": 1e3 * statistics.median(t_env),
        "env_step_ms_mean": 1e3 * statistics.fmean(t_env),
    }


def bench_train(cfg, steps: int, episode_len: float) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as out:
        run = override(
            cfg,
            {
                "out_dir": out,
                "run_name": "bench",
                "max_env_steps": steps,
                "episodes": 10**6,
                "log.progress": False,
                "log.tensorboard": False,
                "checkpoint.every_episodes": 0,
                "replay.save_in_checkpoint": False,
                "eval.every_episodes": 10**6,
                "eval.n_cases": 1,
                "sac.random_steps": min(cfg.sac.random_steps, steps // 3),
                "sac.learning_starts": min(cfg.sac.learning_starts, steps // 3),
            },
        )
        t0 = time.perf_counter()
        summary = train(run)
        wall = time.perf_counter() - t0
        timing = summary["timing_this_session"]
        train_s = timing["session_s"] - timing["eval_s"] - timing["checkpoint_s"]
        learn_steps = summary["env_steps"] - run.sac.learning_starts
        # steady state: time per env step once updates run = env step + UTD x update
        per_step_s = timing["env_step_ms"] / 1e3 + run.sac.utd_ratio * timing["update_ms"] / 1e3
        mean_len = summary["env_steps"] / max(summary["episodes"], 1)
        return {
            "train_wall_s": wall,
            "train_env_steps_per_s": summary["env_steps"] / train_s,
            "train_updates_per_s": summary["updates"] / max(train_s, 1e-9),
            "steady_env_steps_per_s": 1.0 / per_step_s,
            "update_ms_in_train": timing["update_ms"],
            "env_step_ms_in_train": timing["env_step_ms"],
            "learning_env_steps": learn_steps,
            "mean_episode_len": mean_len,
            f"min_per_1000_episodes_at_{episode_len:g}_steps": 1000 * episode_len * per_step_s / 60,
        }


def main() -> int:
    args = parse_args()
    if args.json is not None:  # before the measurement, not after it
        from saccl.safeio import check_writable_dir

        check_writable_dir(args.json.parent, "--json")
    results = []
    for threads in args.threads:
        cfg = build_cfg(args, threads)
        row = {
            "threads": threads,
            "variant": cfg.variant,
            "hidden": list(cfg.agent.hidden_sizes),
            "batch": cfg.sac.batch_size,
            "utd": cfg.sac.utd_ratio,
        }
        row.update(bench_components(cfg, args.updates, args.env_steps))
        if args.train_steps:
            row.update(bench_train(cfg, args.train_steps, args.episode_len))
        results.append(row)
        print(
            " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
            flush=True,
        )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
