"""The ablation: train (or load) each variant with one budget, evaluate all on a test set, and write the
paper-style table with the paper's published numbers beside ours.

    python eval/compare.py --scenario fixed                          # the paper's budget, 8000 episodes each
    python eval/compare.py --scenario fixed --episodes 200 --set threads=1   # a SHORTENED smoke budget
    python eval/compare.py --scenario unknown --variants saccl --run saccl=runs/unknown__saccl__0__2026...

Runs go to --runs-dir/<scenario>__<variant>__s<seed>__<episodes>ep and are reused when finished
(--retrain to start over). Output (--out, default <runs-dir>/<scenario>_report): ablation.md,
ablation.json, and per method episodes.csv, summary.md, paths.png, training_curves.png. A budget under
the paper's 8000 episodes is labelled SHORTENED in the table. Details: docs/evaluation.md.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--scenario",
        default="fixed",
        help="training scenario: free | fixed | unknown | a file (default fixed)",
    )
    p.add_argument(
        "--testset", default="", help="test set (default: the shipped one named like the scenario)"
    )
    p.add_argument(
        "--variants",
        default=None,
        help="comma-separated (default the paper's four: sac,sac_cl,sac_lstm,saccl)",
    )
    p.add_argument(
        "--episodes",
        type=int_in(1),
        default=8000,
        help="training budget per variant (default 8000, the paper's)",
    )
    p.add_argument("--seed", type=int_in(0), default=0, help="training seed, the same for every variant")
    p.add_argument("--runs-dir", type=Path, default=Path("runs/compare"))
    p.add_argument(
        "--run",
        action="append",
        default=[],
        metavar="VARIANT=RUN_DIR",
        help="use this finished run (repeatable)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="TrainConfig override for every variant",
    )
    p.add_argument("--retrain", action="store_true", help="train even if a finished run of that name exists")
    p.add_argument(
        "--early-stop",
        action="store_true",
        help="keep the trainer's early stop (default: full budget for all)",
    )
    p.add_argument(
        "--no-scale-curriculum",
        action="store_true",
        help="keep 500 episodes per region even with a short budget",
    )
    p.add_argument(
        "--no-train", action="store_true", help="only evaluate runs that exist; others are 'not run'"
    )
    p.add_argument(
        "--baselines", default="gradient,random", help="baselines to add to the table ('' for none)"
    )
    p.add_argument("--noise-seeds", type=int_in(1), default=1)
    p.add_argument("--plot-cases", default="0,1,2,3,4,5", help="test-set indices for paths.png")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from saccl.safeio import check_writable_dir

    if args.out is not None:  # before any training starts
        check_writable_dir(args.out, "--out")
    from saccl.config import ConfigError, parse_overrides
    from saccl.evaluation.protocol import EvalConfig
    from saccl.evaluation.reports import PAPER_VARIANTS
    from saccl.experiments.ablation import AblationConfig, run_ablation
    from saccl.task.scenario import scenario_stem

    try:
        runs = {}
        for item in args.run:
            variant, sep, path = item.partition("=")
            if not sep:
                raise ConfigError(f"expected VARIANT=RUN_DIR, got {item!r}", "--run")
            runs[variant.strip()] = Path(path)
        cfg = AblationConfig(
            scenario=args.scenario,
            testset=args.testset,
            variants=PAPER_VARIANTS
            if args.variants is None
            else tuple(v.strip() for v in args.variants.split(",") if v.strip()),
            episodes=args.episodes,
            seed=args.seed,
            runs_dir=args.runs_dir,
            scale_curriculum=not args.no_scale_curriculum,
            early_stop=args.early_stop,
            retrain=args.retrain,
            train_overrides=parse_overrides(args.set),
            runs=runs,
        )
        out = args.out or args.runs_dir / f"{scenario_stem(args.scenario)}_report"
        record = run_ablation(
            cfg,
            out,
            eval_config=EvalConfig(noise_seeds=args.noise_seeds, progress=not args.no_progress),
            baselines=tuple(b.strip() for b in args.baselines.split(",") if b.strip()),
            train_missing=not args.no_train,
            plot_cases=[int(i) for i in args.plot_cases.split(",") if i.strip()],
        )
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(record["markdown"])
    print(f"wrote {out / 'ablation.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
