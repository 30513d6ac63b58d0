"""Check an exported searcher: its checksums, then parity with the recorded env episodes (docs/deploy.md).

    python eval/check_export.py exported/saccl-sites

Runs with numpy, pydantic and onnxruntime alone (no torch, TorchRL, MuJoCo or gym). Prints the parity line, with
the mean time of one Searcher.step; exit status 1 if parity fails, 2 if the folder is refused.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, run_cli  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path, help="a folder written by eval/export.py")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from saccl.deploy.parity import check_parity

    report = check_parity(args.folder)
    print(report.line())
    return 0 if report.passed else 1


if __name__ == "__main__":
    sys.exit(run_cli(main))
