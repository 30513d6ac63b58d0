"""Ray overheads and scaling on this machine (docs/distributed.md): per task, per actor call, per collected
episode and weight push; evaluation with 1 and 2 workers against the serial run.

    PYTHONPATH=. python bench/bench_ray.py [--cases 20] [--policy gradient] [--testset fixed]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _noop() -> int:
    return 0


class _Echo:
    def call(self, x=None):
        return x


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", type=int, default=20)
    p.add_argument("--policy", default="gradient")
    p.add_argument("--testset", default="fixed")
    p.add_argument("--cpus", type=int, default=2)
    args = p.parse_args()

    import ray
    import torch

    from saccl.evaluation.distributed import evaluate_distributed, init_ray
    from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy, set_single_thread
    from saccl.task.testset import load_testset

    out: dict[str, float] = {}
    t0 = time.perf_counter()
    init_ray(None, num_cpus=args.cpus)
    out["ray_init_s"] = time.perf_counter() - t0

    task = ray.remote(num_cpus=1)(_noop)
    ray.get(task.remote())  # a worker up
    t0 = time.perf_counter()
    ray.get([task.remote() for _ in range(200)])
    out["task_overhead_ms"] = (time.perf_counter() - t0) / 200 * 1e3
    t0 = time.perf_counter()
    for _ in range(50):
        ray.get(task.remote())
    out["task_roundtrip_ms"] = (time.perf_counter() - t0) / 50 * 1e3

    actor = ray.remote(num_cpus=0)(_Echo).remote()
    ray.get(actor.call.remote())
    t0 = time.perf_counter()
    for _ in range(200):
        ray.get(actor.call.remote())
    out["actor_call_ms"] = (time.perf_counter() - t0) / 200 * 1e3
    # A collected episode (150 transitions of the default observation) and a weight push (256x256 actor).
    from tensordict import TensorDict

    episode = TensorDict(
        {
            "observation": torch.randn(150, 31),
            "action": torch.randn(150, 2),
            ("next", "observation"): torch.randn(150, 31),
            ("next", "reward"): torch.randn(150, 1),
            ("next", "done"): torch.zeros(150, 1, dtype=torch.bool),
        },
        batch_size=[150],
    )
    t0 = time.perf_counter()
    for _ in range(50):
        ray.get(actor.call.remote(episode))
    out["episode_roundtrip_ms"] = (time.perf_counter() - t0) / 50 * 1e3
    weights = {"w1": torch.randn(256, 31), "w2": torch.randn(256, 256), "w3": torch.randn(4, 256)}
    t0 = time.perf_counter()
    for _ in range(50):
        ref = ray.put(weights)
        ray.get(actor.call.remote(ref))
    out["weight_push_ms"] = (time.perf_counter() - t0) / 50 * 1e3
    ray.kill(actor)

    testset = load_testset(args.testset).subset(range(args.cases))
    config = EvalConfig(progress=False)
    loaded = load_policy(args.policy)
    set_single_thread()
    t0 = time.perf_counter()
    serial = evaluate(loaded, testset, config)
    out["eval_serial_s"] = time.perf_counter() - t0
    for n in (1, 2):
        t0, first = time.perf_counter(), []
        result = evaluate_distributed(
            args.policy,
            testset,
            config,
            name=loaded.name,
            num_workers=n,
            on_case=lambda _i, _e, first=first: first or first.append(time.perf_counter()),
        )
        out[f"eval_ray{n}_s"] = time.perf_counter() - t0
        out[f"eval_ray{n}_first_case_s"] = first[0] - t0  # worker start-up (imports, policy) + one case
        assert [repr(e.row()) for e in result.episodes] == [repr(e.row()) for e in serial.episodes]
    ray.shutdown()
    print(json.dumps({k: round(v, 3) for k, v in out.items()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
