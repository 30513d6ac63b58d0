"""Feed a robot's log (time, pose, CPM, ranges) through the searcher's estimator (docs/deploy.md, "Logs").

    python eval/replay_log.py assets/logs/real_scene_drive.csv
    python eval/replay_log.py LOG.csv --site SITE.json --searcher exported/saccl-sites --out runs/replay

Writes OUT/estimates.csv (the estimate after every reading: mean, 95% ellipse, intensity, background),
OUT/estimates.png when matplotlib is installed and OUT/replay.rrd when rerun-sdk is, and prints the final
estimate. The site file defaults to LOG's sibling <stem>.site.json; the estimator's settings come from
--searcher (an exported bundle) or are the defaults. Runs with numpy, pydantic and onnxruntime alone.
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
    p.add_argument("log", type=Path, help="the log, CSV with a header")
    p.add_argument("--site", type=Path, default=None, help="the site file (default: LOG's <stem>.site.json)")
    p.add_argument(
        "--searcher", type=Path, default=None, help="an exported bundle whose estimator settings to use"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/replay_log/<stem>)")
    p.add_argument("--seed", type=int_in(0, 2**63 - 1), default=0, help="the filter's seed (default 0)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from saccl.config import ConfigError
    from saccl.deploy import drivelog
    from saccl.deploy.site import load_site
    from saccl.safeio import check_writable_dir

    if not args.log.is_file():
        raise ConfigError(
            "a folder, not a log file" if args.log.is_dir() else "no such file", source=str(args.log)
        )
    site_path = args.site or args.log.with_suffix(".site.json")
    if args.site is None and not site_path.is_file():
        raise ConfigError(f"no site file {site_path.name} beside the log; pass --site", source=str(args.log))
    site = load_site(site_path)
    estimator = None
    if args.searcher is not None:
        from saccl.deploy.bundle import read_bundle

        estimator = read_bundle(args.searcher, parity=False).observation.estimator
    log = drivelog.read_log(args.log, site)
    out = args.out or Path("runs/replay_log") / args.log.stem
    check_writable_dir(out, "output folder")
    out.mkdir(parents=True, exist_ok=True)
    track = drivelog.replay_estimates(log, site, estimator, seed=args.seed)
    written = [drivelog.write_estimates(track, out / "estimates.csv")]
    for what, fn, name, extra in (
        ("plot", drivelog.plot_estimates, "estimates.png", "matplotlib"),
        ("recording", drivelog.record_estimates, "replay.rrd", "rerun-sdk"),
    ):
        try:
            written.append(fn(track, site, out / name))
        except ImportError:
            stale = " (the one in OUT is from an earlier replay)" if (out / name).exists() else ""
            print(f"note: no {what}: {extra} is not installed (pip install {extra}){stale}", file=sys.stderr)
    duration = track[-1, 0] - track[0, 0]
    x, y, a, b = track[-1, 4], track[-1, 5], track[-1, 6], track[-1, 7]
    print(
        f"{len(log)} readings over {duration:g} s; final estimate ({x:.2f}, {y:.2f}) m, 95% ellipse "
        f"{a:.2f} x {b:.2f} m (semi-axes)"
    )
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
