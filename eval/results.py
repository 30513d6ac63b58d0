"""Regenerate docs/results.md: every shipped protocol, the baselines, and every finished training run found.

    python eval/results.py                          # scans runs/ for finished runs; writes docs/results.md
    python eval/results.py --runs-dir runs/compare --out /tmp/results.md

Nothing is trained here (train with eval/compare.py or train/sac.py first). The per-method outputs
(CSV, summaries, plots) go to --work (default runs/results/<protocol>/).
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

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--runs-dir", type=Path, default=Path("runs"), help="where to look for finished runs (default runs/)"
    )
    p.add_argument("--protocols", default="free,fixed,unknown")
    p.add_argument("--baselines", default="gradient,random")
    p.add_argument("--work", type=Path, default=Path("runs/results"))
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from saccl.safeio import check_writable_dir

    check_writable_dir(args.out.parent, "--out")  # before the evaluations run
    check_writable_dir(args.work, "--work")
    from saccl.config import ConfigError
    from saccl.evaluation.protocol import EvalConfig
    from saccl.evaluation.reports import results_markdown
    from saccl.experiments.ablation import ABLATION_VARIANTS, AblationConfig, find_runs, run_ablation

    records = []
    try:
        for protocol in [p.strip() for p in args.protocols.split(",") if p.strip()]:
            runs = find_runs(args.runs_dir, protocol, ABLATION_VARIANTS)
            cfg = AblationConfig(scenario=protocol, runs=runs)
            records.append(
                run_ablation(
                    cfg,
                    args.work / protocol,
                    eval_config=EvalConfig(progress=not args.no_progress),
                    baselines=tuple(b.strip() for b in args.baselines.split(",") if b.strip()),
                    train_missing=False,
                )
            )
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    command = "python eval/results.py" + (
        "" if args.runs_dir == Path("runs") else f" --runs-dir {args.runs_dir}"
    )
    text = results_markdown(records, command=command, runs_dir=str(args.runs_dir))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text, encoding="utf-8")
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
