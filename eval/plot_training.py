"""Training curves of a run (the paper's Figs 4, 6, 13): reward, final error and success rate vs episode,
with the curriculum's region changes marked.

    python eval/plot_training.py runs/fixed__saccl__0__20261213-101500            # -> RUN/training_curves.png
    python eval/plot_training.py runs/x/metrics/episodes.csv --out curves.png --window 100
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, float_in, int_in, run_cli  # noqa: E402,F401


def main(argv: list[str] | None = None) -> int:
    p = CliParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="a run directory (its metrics/episodes.csv) or a per-episode CSV")
    p.add_argument("--out", type=Path, default=None, help="image path (default RUN/training_curves.png)")
    p.add_argument("--window", type=int_in(1), default=50, help="rolling-mean window, episodes (default 50)")
    args = p.parse_args(argv)
    from saccl.evaluation.reports import plot_training_curves
    from saccl.safeio import check_writable_dir

    if args.out is not None:
        check_writable_dir(args.out.parent, "--out")

    csv_path = args.run / "metrics" / "episodes.csv" if args.run.is_dir() else args.run
    if not csv_path.is_file():
        print(f"error: {csv_path}: no such file", file=sys.stderr)
        return 2
    run_dir = args.run if args.run.is_dir() else csv_path.parent
    out = args.out or run_dir / "training_curves.png"
    try:
        plot_training_curves(csv_path, out, window=args.window, title=run_dir.name)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
