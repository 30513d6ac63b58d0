#!/usr/bin/env python
"""Cost of one particle-filter update, and of the slab chords against MuJoCo's ray tracer.

    python bench/bench_estimation.py                 # 2000 particles, 0 / 2 / 7 known boxes
    python bench/bench_estimation.py --particles 2000 4000 --repeats 400

One process, one thread: every figure is the median of ``--rounds`` rounds of ``--repeats`` updates, with
readings drawn around the paper's source, in CPU time of this process (``time.process_time``), so that
other work on a shared machine inflates it less than wall time would. The issue's budget is 2 ms per update with 2000 particles.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from saccl.estimation.filter import EstimatorConfig, ParticleFilter, SiteMap, slab_chords  # noqa: E402


def boxes(k: int, rng: np.random.Generator) -> np.ndarray:
    out = [(6.0, 10.0, 1.0, 1.0, 0.0), (14.0, 12.0, 1.0, 1.0, 0.0)]
    while len(out) < k:
        out.append((*rng.uniform(2.0, 18.0, 2), *rng.uniform(0.5, 1.5, 2), rng.uniform(0.0, math.pi)))
    return np.asarray(out[:k], dtype=float).reshape(-1, 5)


def time_updates(n: int, k: int, repeats: int, rounds: int, background_known: bool) -> float:
    """Median ms per update."""
    rng = np.random.default_rng(0)
    b = boxes(k, rng)
    site = SiteMap((20.0, 20.0), b, np.full(len(b), 10.0), 1.0, 20.0 if background_known else None)
    per = []
    for r in range(rounds):
        pf = ParticleFilter(site, EstimatorConfig(n_particles=n), np.random.default_rng(r))
        path = np.column_stack([np.full(repeats, 10.0), np.linspace(1.0, 15.0, repeats)])
        counts = rng.poisson(np.maximum(1.0, 92.0 / np.maximum((path[:, 1] - 16.0) ** 2, 0.25)) + 0.33)
        t0 = time.process_time()
        for det, c in zip(path, counts, strict=True):
            pf.update(det, int(c))
        per.append((time.process_time() - t0) / repeats * 1e3)
    return statistics.median(per)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--particles", type=int, nargs="+", default=[2000])
    p.add_argument("--boxes", type=int, nargs="+", default=[0, 2, 7])
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args(argv)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    print("| particles | known boxes | background | ms per update (median of rounds) |")
    print("|---|---|---|---|")
    for n in args.particles:
        for k in args.boxes:
            for known in (True, False):
                ms = time_updates(n, k, args.repeats, args.rounds, known)
                print(f"| {n} | {k} | {'given' if known else 'estimated'} | {ms:.3f} |")
    # Slab chords for many segments at once, against one mj_ray march per segment.
    from saccl.sim.radiation import ChordTracer
    from saccl.sim.world import World
    from saccl.task.scenario import Obstacle

    rng = np.random.default_rng(1)
    b = boxes(7, rng)
    w = World(arena_size_m=(20.0, 20.0), obstacle_slots=7)
    w.set_obstacles([Obstacle(center=tuple(r[:2]), size=(2 * r[2], 2 * r[3]), yaw=r[4]) for r in b])
    tracer = ChordTracer(w.model, 3)
    a = rng.uniform(0, 20, (2000, 2))
    det = np.array([10.0, 3.0])
    t0 = time.process_time()
    for _ in range(20):
        slab_chords(b, a, det)
    slab_us = (time.process_time() - t0) / 20 / len(a) * 1e6
    z = float(w.detector_position()[2])
    t0 = time.process_time()
    for p0 in a[:500]:
        tracer.chords(w.data, (*p0, z), (*det, z))
    ray_us = (time.process_time() - t0) / 500 * 1e6
    print(
        f"\nchords of 2000 segments through 7 boxes: slab {slab_us:.2f} us per segment (vectorised), "
        f"mj_ray tracer {ray_us:.1f} us per segment ({ray_us / slab_us:.0f}x)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
