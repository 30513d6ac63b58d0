"""Export a trained policy as a searcher a robot runs without torch (docs/deploy.md).

    python eval/export.py saccl-sites --out exported/saccl-sites
    python eval/export.py runs/fixed/my_run --out exported/my_run --testset unknown --episodes 5

Writes DIR/actor.onnx, DIR/parity.json (episodes of the test set, recorded with the torch actor in the
env) and DIR/searcher.json with its checksum, after replaying the episodes through the ONNX searcher; it
prints the parity line. If parity fails nothing is written (an earlier export in DIR stays) and the exit
status is 2. Needs the export extra: pip install -e ".[export]".
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, int_in, run_cli  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.epilog = __doc__.split("\n", 1)[1]
    p.add_argument("policy", help="a shipped policy name, a run directory or a policy.pt")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="the bundle folder to write (empty, new, or an earlier export)",
    )
    p.add_argument(
        "--testset",
        default="fixed",
        help="test set whose first cases are recorded for parity (default fixed)",
    )
    p.add_argument(
        "--episodes", type=int_in(1, 1000), default=3, help="cases recorded for parity (default 3)"
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        from saccl.deploy.export import export
    except ImportError as err:
        raise SystemExit(
            f'error: export needs the export extra (pip install -e ".[export]"): {err}'
        ) from None
    report = export(args.policy, args.out, testset=args.testset, episodes=args.episodes)
    print(report.line())
    print(f"wrote {args.out}/actor.onnx, parity.json, searcher.json")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
