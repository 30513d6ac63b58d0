"""The paper's real-scene check: fit the survey, import the field, search in it (docs/survey.md).

    python eval/real_scene.py                                  # fit + gradient, pf_infotaxis on 100 cases
    python eval/real_scene.py --policy runs/x --policy saccl-fixed --out runs/real_scene
    python eval/real_scene.py --field fitted --n 20            # search in the fitted model instead
    python eval/real_scene.py --make-survey                    # rewrite the SYNTHETIC survey (seeded)
    python eval/real_scene.py --make-testset                   # rewrite eval/testsets/real_scene.json
    python eval/real_scene.py --make-log                       # rewrite assets/logs/real_scene_drive.* (SYNTHETIC)

It prints the Eq. 18 fit (K, H_b with standard errors, each obstacle's mu * thickness), writes the
residual plot, runs the paper's single search (start (3.0, 0.5) m, facing into the room) with each
policy and reports where it ended beside the paper's (1.4, 4.8) m / 0.22 m, then the 100-case table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import (  # noqa: E402
    CliParser,
    atomic_write_text,
    check_writable_dir,
    float_in,
    int_in,
    run_cli,
    short,
)


def line_numbers(text: str) -> list[int]:
    """An argparse ``type``: ``"12,15"`` -> ``[12, 15]``, file lines (>= 1)."""
    out = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if not part.isdigit() or int(part) < 1:
            raise argparse.ArgumentTypeError(
                f"expected line numbers >= 1 separated by commas, got {short(part, 40)}"
            )
        out.append(int(part))
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--policy",
        action="append",
        default=[],
        help="a baseline name, shipped policy name or run dir (repeatable; default gradient, pf_infotaxis)",
    )
    p.add_argument(
        "--field",
        choices=("measured", "fitted", "analytic"),
        default=None,
        help="field model to search in (default: the scene's, measured)",
    )
    p.add_argument("--survey", type=Path, default=None, help="fit this survey file instead of the scene's")
    p.add_argument(
        "--exclude-within",
        type=float_in(0.0, 100.0),
        default=1.0,
        help="leave readings closer than this to the source out of the fit, m (default 1, the paper)",
    )
    p.add_argument(
        "--exclude-lines",
        type=line_numbers,
        default=[],
        help="file lines to leave out of the fit, e.g. 12,15",
    )
    p.add_argument(
        "--n",
        type=int_in(0, 100_000),
        default=100,
        help="cases of the test set to run (default 100; 0 = only the single check)",
    )
    p.add_argument("--noise-seeds", type=int_in(1, 1000), default=1)
    p.add_argument("--out", type=Path, default=Path("runs/real_scene"), help="output folder")
    p.add_argument("--make-survey", action="store_true", help="rewrite assets/scenes/real_scene_survey.csv")
    p.add_argument("--make-testset", action="store_true", help="rewrite eval/testsets/real_scene.json")
    p.add_argument(
        "--make-log",
        action="store_true",
        help="rewrite the SYNTHETIC drive log assets/logs/real_scene_drive.csv",
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except SystemExit as done:
        return int(done.code or 0)
    from saccl import paths
    from saccl.config import ConfigError
    from saccl.evaluation.protocol import summarize
    from saccl.experiments import real_scene as rs
    from saccl.task.survey import load_survey, save_survey
    from saccl.task.testset import load_testset, save_testset

    if args.make_survey:
        survey = rs.synthesize_survey(rs.load_scene())
        path = save_survey(survey, rs.scene_path(rs.SURVEY_FILE), comments=rs.SURVEY_COMMENTS)
        print(f"wrote {path} ({len(survey)} readings, SYNTHETIC)")
    if args.make_testset:
        path = save_testset(rs.scene_testset(), paths.testsets_dir() / "real_scene.json")
        print(f"wrote {path}")
    if args.make_log:
        from saccl.config import write_json

        text, site = rs.drive_log()
        log = paths.logs_dir() / rs.LOG_FILE
        log.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(log, text)
        write_json(site, log.with_suffix(".site.json"))
        print(f"wrote {log} and {log.with_suffix('.site.json')} (SYNTHETIC)")
    if args.make_survey or args.make_testset or args.make_log:
        return 0

    check_writable_dir(args.out, "--out")
    policies = args.policy or ["gradient", "pf_infotaxis"]
    from saccl.evaluation.protocol import load_policy

    arena_m = rs.load_scene(args.field).arena
    for name in policies:  # a bad name or file is one line before the fit writes anything
        load_policy(name, arena_m=arena_m)
    survey_path = args.survey or rs.scene_path(rs.SURVEY_FILE)
    survey = load_survey(survey_path)
    try:
        survey.check_lines(args.exclude_lines)
    except ValueError as err:
        raise ConfigError(f"{err} of {survey_path}", "--exclude-lines") from None
    try:
        fit = survey.fit(exclude_within_m=args.exclude_within, exclude_rows=args.exclude_lines)
    except ValueError as err:  # too few rows left to fit
        raise ConfigError(f"cannot fit Eq. 18: {err}", "", str(survey_path)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"survey {survey_path}: {len(survey)} readings ({survey.description or 'no description'})")
    print(fit.summary())
    plot = rs.plot_fit(survey, fit, args.out / "fit_residuals.png")
    print(f"residual plot: {plot}")

    check = rs.check_case()
    from saccl.task.testset import TestSet

    check_set = TestSet(name="real_scene_check", cases=(check,))
    report = {
        "fit": {
            "K_cpm_m2": fit.k_cpm_m2,
            "K_se": fit.se("K"),
            "H_b_cpm": fit.background_cpm,
            "H_b_se": fit.se("H_b"),
            "tau": fit.attenuation,
            "pearson_chi2_dof": fit.pearson_chi2_dof,
        },
        "check": {},
        "testset": {},
    }
    print(
        f"\nthe paper's check: start {rs.CHECK_START_XY} m, source {rs.PAPER_SOURCE_XY} m, field "
        f"{args.field or 'measured'}"
    )
    print(
        f"{'policy':<24} {'found at (m)':<16} {'error (m)':>9} {'steps':>6}   paper: "
        f"{rs.PAPER_FOUND_XY} m, {rs.PAPER_ERROR_M} m"
    )
    for name in policies:
        res = rs.evaluate_in_scene(name, check_set, args.field)
        ep = res.episodes[0]
        err = rs.distance(ep.end_xy, rs.PAPER_SOURCE_XY)
        print(f"{name:<24} ({ep.end_xy[0]:.2f}, {ep.end_xy[1]:.2f})     {err:>9.2f} {ep.steps:>6}")
        report["check"][name] = {
            "found_xy": list(ep.end_xy),
            "error_m": err,
            "steps": ep.steps,
            "success": ep.success,
        }
    if args.n:
        shipped = paths.testsets_dir() / "real_scene.json"
        ts = load_testset(shipped) if shipped.is_file() else rs.scene_testset()
        ts = ts.subset(range(min(args.n, len(ts))))
        print(f"\n{len(ts)} cases x {args.noise_seeds} noise seeds ({ts.name})")
        print(
            f"{'policy':<24} {'success':>8} {'mean err':>9} {'median err':>11} {'steps':>6} {'collisions':>10}"
        )
        for name in policies:
            res = rs.evaluate_in_scene(name, ts, args.field, args.noise_seeds)
            m = summarize(res.episodes)
            print(
                f"{name:<24} {m.success_rate:>8.0%} {m.mean_error_m:>9.2f} {m.median_error_m:>11.2f} "
                f"{m.mean_steps:>6.1f} {m.mean_collisions:>10.2f}"
            )
            report["testset"][name] = {
                "episodes": m.n_episodes,
                "success_rate": m.success_rate,
                "mean_error_m": m.mean_error_m,
                "median_error_m": m.median_error_m,
                "mean_steps": m.mean_steps,
                "mean_collisions": m.mean_collisions,
            }
    atomic_write_text(args.out / "real_scene.json", json.dumps(report, indent=1))
    print(f"\nwrote {args.out / 'real_scene.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
