#!/usr/bin/env python
"""Time of one ``Searcher.step`` (filter, observation, actor, speed rule) on one core (docs/deploy.md).

    taskset -c 0 python bench/bench_searcher.py              # exports saccl-sites to a temporary folder
    taskset -c 0 python bench/bench_searcher.py --bundle exported/saccl-sites --rounds 5

Replays the bundle's recorded parity episodes through the searcher ``--rounds`` times (one onnxruntime
thread, numpy as installed) and prints the mean, median and 95th percentile of the step time in ms, and
the share spent in the belief's particle filter (its update and estimate). ``taskset -c 0`` holds it to one
core; the script also sets one thread for onnxruntime and the BLAS.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--bundle", type=Path, default=None, help="an exported folder (default: export saccl-sites)"
    )
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    from saccl.deploy.bundle import read_bundle
    from saccl.deploy.parity import recorded_episodes, replay
    from saccl.deploy.searcher import Searcher
    from saccl.deploy.site import as_site

    folder = args.bundle
    if folder is None:
        from saccl.deploy.export import export

        folder = Path(tempfile.mkdtemp()) / "saccl-sites"
        export("saccl-sites", folder, testset="sites_obstacles", episodes=10)
    bundle = read_bundle(folder)
    episodes = recorded_episodes(bundle)
    searcher = Searcher(bundle, as_site(episodes[0]["site"]))
    observer = searcher._observer
    absorb = observer.absorb
    pf_time = [0.0]

    def timed_absorb(*a, **k):  # the filter's update and its estimate
        t0 = time.perf_counter()
        absorb(*a, **k)
        pf_time[0] += time.perf_counter() - t0

    observer.absorb = timed_absorb
    times = [seconds for _ in range(args.rounds) for *_, seconds in replay(searcher, episodes)]
    ms = 1000.0 * np.asarray(times)
    print(
        f"{len(ms)} steps ({bundle.spec['source']['policy']}, {bundle.observation.estimator.n_particles} particles): "
        f"mean {ms.mean():.2f} ms, median {np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms per step; "
        f"the particle filter's update and estimate {100 * pf_time[0] / sum(times):.0f}% of it"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
