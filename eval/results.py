"""The paper's tables and figures at equal budgets over seeds: regenerate docs/results.md from the sweep's runs.

    python eval/results.py                  # score the finished runs of results/ablation, write docs/results.md
    python eval/results.py --train          # first train what is missing (resuming stopped runs), then the same
    python eval/results.py --train --scenarios fixed --episodes 200 --runs-dir runs/smoke --out /tmp/r.md
    python eval/results.py --train --engine ray --address auto   # the grid as Ray tasks on a cluster

The grid (scenarios x variants x seeds, one budget for all) is saccl/experiments/sweep.py's; each run's
test-set score is cached in the run and redone only when its policy or the scoring code changes. With the
default --runs-dir the page also holds the follow-up grids (saccl.experiments.jobs.FOLLOW_UPS: results/paper,
results/lstm; --train trains them after the grid). Figures go to img/ beside --out. Details:
docs/evaluation.md ("The paper's tables").
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, int_in, run_cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SWEEP_RUNS_DIR = Path(
    "results/ablation"
)  # SweepConfig.runs_dir (a test keeps them equal); importing it loads torch


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--runs-dir",
        type=Path,
        default=None,
        help=f"the sweep's runs (default {SWEEP_RUNS_DIR} of this checkout: the committed grid)",
    )
    p.add_argument("--scenarios", default="fixed,unknown,free")
    p.add_argument(
        "--train", action="store_true", help="train the grid's missing runs first (resumes stopped ones)"
    )
    p.add_argument("--episodes", type=int_in(1), default=3000, help="the budget of every run (default 3000)")
    p.add_argument(
        "--parallel",
        type=int_in(1),
        default=2,
        help="trainings at once with --train, and scoring processes (default 2)",
    )
    p.add_argument(
        "--engine",
        choices=("subprocess", "ray"),
        default="subprocess",
        help="how --train runs the jobs: local processes (default) or Ray tasks (docs/distributed.md)",
    )
    p.add_argument(
        "--address", default=None, help="--engine ray: a cluster (auto, HOST:PORT); default a local one"
    )
    p.add_argument("--num-cpus", type=int_in(1), default=1, help="--engine ray: CPUs per job (default 1)")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.out = args.out.resolve()
    from saccl.config import ConfigError
    from saccl.safeio import check_writable_dir

    if args.out.is_dir():
        raise ConfigError(f"{args.out} is a folder; give the page's .md file", "--out")
    check_writable_dir(args.out.parent, "--out")  # before any training or evaluation
    if args.runs_dir is not None and args.runs_dir.exists() and not args.runs_dir.is_dir():
        raise ConfigError(f"{args.runs_dir}: not a folder", "--runs-dir")
    if args.runs_dir is not None and not args.runs_dir.exists() and not args.train:
        raise ConfigError(f"{args.runs_dir}: no such folder (--train makes one)", "--runs-dir")
    from saccl.experiments.ablation import collect, figures, follow_up_figures, results_page
    from saccl.experiments.sweep import FOLLOW_UPS, SweepConfig, follow_up, run_sweep

    runs_dir = (args.runs_dir or ROOT / SWEEP_RUNS_DIR).resolve()
    if runs_dir.is_relative_to(ROOT):
        runs_dir = runs_dir.relative_to(ROOT)  # the page names it as a user of this checkout types it
        os.chdir(ROOT)
    engine = {"parallel": args.parallel, "engine": args.engine, "num_cpus": args.num_cpus}
    cfg = SweepConfig(
        scenarios=tuple(s.strip() for s in args.scenarios.split(",") if s.strip()),
        episodes=args.episodes,
        runs_dir=runs_dir,
        **engine,
    )
    default = SweepConfig()
    the_grid = (cfg.runs_dir, cfg.scenarios, cfg.episodes) == (
        default.runs_dir,
        default.scenarios,
        default.episodes,
    )
    follow_ups = {name: replace(follow_up(name), **engine) for name in FOLLOW_UPS} if the_grid else {}
    if args.train:
        states: dict[str, str] = {}  # grid/job -> state
        for name, grid in (("ablation", cfg), *follow_ups.items()):
            states |= {f"{name}/{job}": v for job, v in run_sweep(grid, address=args.address).items()}
            if any(v != "done" for v in states.values()):
                break
        left = sum(v != "done" for v in states.values())
        if left:  # stopped (a signal) or a job failed: no minutes of scoring in a session that is ending
            print(
                f"the grids are not complete ({left} of {len(states)} jobs not done); the page was not written: "
                "run again to resume, or `python eval/results.py` (no --train) for a page of the finished runs",
                file=sys.stderr,
            )
            return 1
    grids = collect(cfg)
    img = args.out.parent / "img"
    figs = {g.scenario: figures(g, img) for g in grids}
    command = "python eval/results.py" + "".join(
        f" {flag} {value}"
        for flag, value, default in (
            ("--runs-dir", runs_dir, SWEEP_RUNS_DIR),
            ("--scenarios", args.scenarios, "fixed,unknown,free"),
            ("--episodes", args.episodes, 3000),
        )
        if value != default
    )
    follow = [(name, grid, collect(grid, baselines=())) for name, grid in follow_ups.items()]
    follow_figs = {name: [f for g in gs for f in follow_up_figures(name, g, img)] for name, _c, gs in follow}
    text = results_page(
        grids,
        figs,
        command=command,
        cfg=cfg,
        page_dir=args.out.parent,
        follow_ups=follow,
        follow_up_figs=follow_figs,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
