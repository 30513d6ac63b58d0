"""Validation cost: the evaluation protocol (what training validates with) against a TorchRL rollout.

    python bench/bench_validation.py                 # 20 validation cases, an untrained saccl_belief actor

Both run the same cases with the same noise seeds and the same deterministic actor, so they must give the
same episodes (checked); the table is ms per env step, measured in one process, one thread, interleaved
(rollout, protocol, rollout, protocol, ...) so that machine noise hits both alike. The rollout is the
validation training used before the one-protocol change (``env.rollout`` over a TorchRL-wrapped env).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import saccl  # noqa: E402, F401 - first: it drops a MUJOCO_GL that mujoco (imported by torchrl) rejects

# isort: split

import torch  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

from saccl.agents.sac import make_actor  # noqa: E402
from saccl.evaluation.protocol import EvalConfig, TorchActorPolicy, evaluate  # noqa: E402
from saccl.task.catalog import load_scenario  # noqa: E402
from saccl.training import make_config  # noqa: E402
from saccl.training.envs import make_env  # noqa: E402
from saccl.training.validation import validation_set  # noqa: E402


def rollout_validation(actor, env, testset) -> tuple[list[tuple[bool, float, int]], int]:
    """The pre-change validation: one TorchRL rollout per case, seeded with the case's seed."""
    out, steps = [], 0
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        for entry in testset:
            td = env.reset(seed=entry.seed, options={"case": entry.case})
            roll = env.rollout(
                entry.case.max_steps + 1, actor, auto_reset=False, tensordict=td, break_when_any_done=True
            )
            last = roll[-1]["next"]
            out.append(
                (bool(last["is_success"]), round(float(last["distance_m"]), 4), int(last["step_count"]))
            )
            steps += int(last["step_count"])
    return out, steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--scenario", default="fixed")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = make_config(None, {"scenario": args.scenario, "eval.n_cases": args.cases})
    scenario = load_scenario(cfg.scenario)
    testset = validation_set(scenario, cfg.eval)
    env = make_env(scenario, cfg.env, seed=cfg.eval.seed)
    actor = make_actor(cfg.agent, env.observation_spec["observation"], env.action_spec).eval()
    policy = TorchActorPolicy(actor)
    quiet = EvalConfig(observer=False, progress=False, keep_paths=False)
    times: dict[str, list[float]] = {"rollout": [], "protocol": []}
    steps = 0
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        ref, steps = rollout_validation(actor, env, testset)
        times["rollout"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        res = evaluate(policy, testset, quiet, env_config=cfg.env)
        times["protocol"].append(time.perf_counter() - t0)
        got = [(e.success, round(e.final_error_m, 4), e.steps) for e in res.episodes]
        if got != ref:
            print("error: the protocol and the rollout disagree on the episodes", file=sys.stderr)
            return 1
    ms = {k: 1e3 * min(v) / steps for k, v in times.items()}
    print(f"{args.cases} cases of {args.scenario}, {steps} env steps per pass, best of {args.repeats}")
    print("| path | ms per env step |\n|---|---|")
    for k, v in ms.items():
        print(f"| {k} | {v:.3f} |")
    print(f"protocol / rollout: {ms['protocol'] / ms['rollout']:.3f} (the same episodes: yes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
