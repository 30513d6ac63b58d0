"""Environment speed: steps/s per scenario, reset cost, and the bare-physics floor of a control period.

    python bench/bench_env.py [--steps 2000] [--scenarios free fixed unknown]

The floor is ``mj_step`` alone for one 1 s control period (100 steps at dt = 0.01 s) on the same world,
with held wheel commands: what any env step must pay. The env step adds the heading controller, the
radiation measurement (ray-marched chords), the range rays, the observation and the info dict.
Timings are wall-clock medians over interleaved blocks in one process; the ratio is the median of the
per-block ratios, which is robust to machine noise.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

import saccl  # noqa: F401
from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401
from saccl.task.env import RadSearchEnv


def bench_scenario(name: str, steps: int, blocks: int = 20) -> dict:
    env = RadSearchEnv(name)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, size=(steps, 2))
    w = env.world
    n_sub = round(env.config.control_period_s / w.model.opt.timestep)
    per_block = max(1, steps // blocks)
    step_t, floor_t, reset_t = [], [], []
    i = 0
    # Interleave env-step, physics-floor and reset blocks so that machine noise hits all three alike.
    for _ in range(blocks):
        t = time.perf_counter()
        for _ in range(per_block):
            _, _, term, trunc, _ = env.step(actions[i % steps])
            i += 1
            if term or trunc:
                env.reset()
        step_t.append((time.perf_counter() - t) / per_block)

        state = w.data.qpos.copy(), w.data.qvel.copy(), w.data.ctrl.copy()
        t = time.perf_counter()
        for _ in range(per_block):
            w.step(n_sub)  # bare physics: held wheel commands, no controller, no sensing
        floor_t.append((time.perf_counter() - t) / per_block)
        w.data.qpos[:], w.data.qvel[:], w.data.ctrl[:] = state
        w.sync()

        t = time.perf_counter()
        for _ in range(5):
            env.reset()
        reset_t.append((time.perf_counter() - t) / 5)
    step_s, floor_s = statistics.median(step_t), statistics.median(floor_t)
    ratios = [a / b for a, b in zip(step_t, floor_t, strict=True)]
    return {
        "scenario": name,
        "step_ms": step_s * 1e3,
        "steps_per_s": 1.0 / step_s,
        "reset_ms": statistics.median(reset_t) * 1e3,
        "physics_ms": floor_s * 1e3,
        "ratio": statistics.median(ratios),
    }


def main() -> None:
    p = CliParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int_in(1), default=3000)
    p.add_argument("--scenarios", nargs="+", default=["free", "fixed", "unknown"])
    args = p.parse_args()
    print(
        f"# bench_env  {time.strftime('%Y-%m-%d %H:%M')}  {platform.processor() or platform.machine()}  "
        f"python {platform.python_version()}"
    )
    print(
        "| scenario | env step (ms) | steps/s | reset (ms) | physics floor per 1 s period (ms) | step / floor |"
    )
    print("|---|---|---|---|---|---|")
    for name in args.scenarios:
        r = bench_scenario(name, args.steps)
        print(
            f"| {r['scenario']} | {r['step_ms']:.3f} | {r['steps_per_s']:.0f} | {r['reset_ms']:.3f} | "
            f"{r['physics_ms']:.3f} | {r['ratio']:.2f} |"
        )


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
