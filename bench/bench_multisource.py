#!/usr/bin/env python
"""Count accuracy and per-source error of the several-source estimator on lawnmower surveys in the env.

    python bench/bench_multisource.py                       # 25 cases per number of sources, 0-3
    python bench/bench_multisource.py --cases 10 --background unknown

Each case is drawn from a 20 m x 20 m free scenario with ``--count`` sources (2,000-20,000 CPM at 1 m,
3 m apart, 10-40 CPM background). The robot drives a lawnmower (rows 4 m apart) in ``RadSearchEnv``, so
the readings are the env's (MuJoCo poses, Poisson counts of every source); an episode ends at the step
limit or when every source is found. ``estimate_sources`` then reads them all. Prints, per true number
of sources: the share whose posterior mode is right, the median distance from each true source to its
nearest estimate (m, over the cases counted right), and the mean estimate time (s).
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

from saccl.estimation.filter import SiteMap  # noqa: E402
from saccl.estimation.multisource import MultiSourceConfig, estimate_sources  # noqa: E402
from saccl.task.env import RadSearchEnv  # noqa: E402
from saccl.task.scenario import Scenario  # noqa: E402

ROWS_M = (2.0, 6.0, 10.0, 14.0, 18.0)


def lawnmower(env: RadSearchEnv, case, seed: int):
    """Readings (detector xy m, counts) of the lawnmower over ``case``."""
    _, info = env.reset(seed=seed, options={"case": case})
    waypoints = [(x, y) for i, y in enumerate(ROWS_M) for x in ((1.0, 19.0) if i % 2 == 0 else (19.0, 1.0))]
    xy, counts = [info["detector_xy"]], [info["counts"]]
    done, k = False, 0
    while not done and k < len(waypoints):
        px, py, _ = info["pose"]
        tx, ty = waypoints[k]
        if math.hypot(tx - px, ty - py) < 0.5:
            k += 1
            continue
        _, _, terminated, truncated, info = env.step(np.array([tx - px, ty - py]))
        xy.append(info["detector_xy"])
        counts.append(info["counts"])
        done = terminated or truncated
    return np.array(xy), np.array(counts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=25, help="cases per number of sources")
    p.add_argument("--counts", type=int, nargs="+", default=[0, 1, 2, 3])
    p.add_argument("--background", choices=["known", "unknown"], default="known")
    p.add_argument("--particles", type=int, default=MultiSourceConfig().n_particles)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    cfg = MultiSourceConfig(n_particles=args.particles)
    print("| sources | cases | count right | median error m | mean s per estimate |\n|---|---|---|---|---|")
    for n in args.counts:
        scenario = Scenario.from_dict(
            {
                "name": f"bench_{n}",
                "source": {
                    "count": n,
                    "intensity_cpm": [2000, 20000],
                    "background_cpm": [10, 40],
                    "min_separation_m": 3.0,
                },
                "max_steps": 200,
                "start_region": [[0.5, 1.5], [0.5, 1.5]],
            }
        )
        env = RadSearchEnv(scenario)
        rng = np.random.default_rng([args.seed, n])
        right, errors, seconds = 0, [], []
        for i in range(args.cases):
            case = scenario.sample_case(rng)
            xy, counts = lawnmower(env, case, seed=i)
            site = SiteMap.from_case(case)
            if args.background == "unknown":
                site = SiteMap(site.arena_m, site.boxes, site.mu_per_m, site.dwell_s, None)
            t0 = time.perf_counter()
            est = estimate_sources(site, xy, counts, cfg, np.random.default_rng([args.seed, n, i]))
            seconds.append(time.perf_counter() - t0)
            if est.count == n:
                right += 1
                errors += [min(math.dist(s.xy, e.mean_xy) for e in est.sources) for s in case.sources]
        median = f"{statistics.median(errors):.2f}" if errors else "-"
        print(
            f"| {n} | {args.cases} | {right / args.cases:.0%} | {median} | {statistics.mean(seconds):.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
