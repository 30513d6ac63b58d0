"""Ship a trained policy with saccl: copy it to assets/policies/<name>.pt and write its card.

    python eval/ship_policy.py results/ablation/fixed__saccl_belief__{0,1,2} saccl-fixed
    python eval/ship_policy.py RUN_DIR NAME --testsets fixed --trained-commit 92b66f0
    python eval/ship_policy.py results/several/several_gate_s{0,1,2}/snapshots/policy_ep*.pt saccl-several \
        --testsets multi_free,multi_fixed,multi_unknown,free,fixed,unknown

Given several candidates it ships the one with the best validation (success, then mean error): a run's
final validation, or a snapshot's at its episode (the run's metrics/eval.csv). The test sets score it,
they do not choose it; a set of several sources is scored per number of sources, as eval/evaluate.py does.

The card (assets/policies/<name>.json) holds the run's config, budget, seed, stop, commit, the date and
machine, and the policy's scores on the shipped test sets (each case once, as eval/evaluate.py).
tests/test_shipped.py checks every shipped policy against its card.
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

from saccl.safeio import CliParser, run_cli  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "source",
        type=Path,
        nargs="+",
        help="finished run directories (their policy.pt), runs' validated snapshots, or one policy file",
    )
    p.add_argument("name", help="the shipped name, e.g. saccl-fixed")
    p.add_argument("--testsets", default="free,fixed,unknown", help="shipped test sets to score it on")
    p.add_argument("--trained-commit", default=None, help="the commit that trained it (if the run lacks one)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from saccl import paths
    from saccl.config import ConfigError
    from saccl.evaluation.shipped import ship
    from saccl.safeio import check_writable_dir

    check_writable_dir(paths.policies_dir(), "assets/policies")
    try:
        card = ship(
            args.source,
            args.name,
            testsets=[t.strip() for t in args.testsets.split(",") if t.strip()],
            trained_commit=args.trained_commit,
        )
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(card.read_text())
    print(f"wrote {card}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
