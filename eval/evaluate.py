"""Evaluate a trained checkpoint or a baseline on a test set.

    python eval/evaluate.py gradient fixed                       # baseline on eval/testsets/fixed.json
    python eval/evaluate.py runs/my_run eval/testsets/unknown.json --noise-seeds 3 --out runs/eval/x
    python eval/evaluate.py saccl_ckpt/ free --record runs/rrd --video runs/vid --video-cases 0,3,7
    python eval/evaluate.py gradient fixed --ray                   # cases sharded over a local Ray
    python eval/evaluate.py runs/my_run unknown --ray HEAD:6379    # ... or over a running cluster

Writes OUT/episodes.csv (one row per episode), OUT/summary.md and OUT/summary.json (per test set and
subgroup), OUT/paths.png and OUT/sources.png. Runs on one core; the same policy and test set give
identical numbers. Protocol and formats: docs/evaluation.md. With ``--ray`` the cases run on Ray workers
(one core each) and the outputs are those of the serial run (docs/distributed.md).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core, and no thread-count-dependent float sums
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a source checkout without install

from saccl.safeio import CliParser, check_writable_dir, int_in, pop_invalid_gl_backend, user_errors  # noqa: E402


def _ints(text: str) -> list[int]:
    try:
        out = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text[:40]!r}") from None
    if not out:
        raise argparse.ArgumentTypeError(f"expected at least one index, got {text[:40]!r}")
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = CliParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    from saccl import paths
    from saccl.evaluation.baselines import BASELINES
    from saccl.evaluation.shipped import shipped_names

    p.add_argument(
        "policy",
        help=f"a baseline ({', '.join(BASELINES)}), a shipped policy ({', '.join(shipped_names())}: "
        "assets/policies), or a trained run directory, checkpoint or policy.pt",
    )
    shipped_sets = sorted(f.stem for f in paths.testsets_dir().glob("*.json"))
    p.add_argument(
        "testset", help=f"{' | '.join(shipped_sets)} (the shipped eval/testsets/*.json) or a test-set .json"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default runs/eval/<testset>__<policy>)"
    )
    p.add_argument(
        "--noise-seeds",
        type=int_in(1, 10_000),
        default=1,
        help="episodes per case, each with its own noise seed (default 1)",
    )
    p.add_argument("--cases", type=_ints, default=None, help="only these test-set indices, e.g. 0,3,7")
    p.add_argument("--limit", type=int_in(1), default=None, help="only the first N cases (smoke runs)")
    p.add_argument(
        "--seed", type=int_in(0, 2**63 - 1), default=0, help="base seed of a random baseline (default 0)"
    )
    p.add_argument(
        "--plot-cases", type=_ints, default=None, help="test-set indices for paths.png (default first 6)"
    )
    p.add_argument("--no-plots", action="store_true", help="skip paths.png and sources.png")
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="DIR",
        help="write one Rerun .rrd per case, named by case id",
    )
    p.add_argument(
        "--record-frames-every",
        type=int_in(0),
        default=1,
        help="camera frames in recordings every N steps (0: none)",
    )
    p.add_argument("--video", type=Path, default=None, metavar="DIR", help="write videos of --video-cases")
    p.add_argument("--video-cases", type=_ints, default=[], help="test-set indices to film, e.g. 0,3,7")
    p.add_argument("--video-fps", type=int_in(1, 120), default=4)
    p.add_argument("--video-format", default="gif", choices=("gif", "mp4"))
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="shard the cases over Ray workers: a local Ray (no ADDRESS) or a cluster (auto, HOST:PORT)",
    )
    p.add_argument(
        "--ray-workers", type=int_in(1), default=None, help="Ray workers (default: the cluster's CPUs)"
    )
    p.add_argument(
        "--ray-cpus", type=int_in(1), default=None, help="CPUs of a local Ray (default: all of them)"
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    gl_problem = pop_invalid_gl_backend()  # before anything imports mujoco (parse_args lists the baselines)
    try:
        args = parse_args(argv)
    except SystemExit as done:  # --help, or a usage error (already printed as one line)
        return int(done.code or 0)

    from saccl.config import ConfigError
    from saccl.evaluation.protocol import EvalConfig, evaluate, load_policy, set_single_thread
    from saccl.evaluation.reports import summary_markdown, write_report
    from saccl.task.testset import load_testset

    try:
        full = load_testset(args.testset)
        chosen = list(range(len(full))) if args.cases is None else args.cases
        bad = [i for i in chosen if not 0 <= i < len(full)]
        if bad:
            raise ConfigError(f"case indices {bad} outside [0, {len(full)})", "--cases")
        if args.limit is not None:
            chosen = chosen[: args.limit]
        testset = full.subset(chosen)
        # --plot-cases and --video-cases are indices into the full test set.
        plot_cases = None if args.plot_cases is None else _positions(args.plot_cases, chosen, "--plot-cases")
        video_cases = _positions(args.video_cases, chosen, "--video-cases")
        several = testset.several_sources
        loaded = load_policy(args.policy, seed=args.seed, arena_m=testset[0].case.arena, several=several)
        if several:  # before the rendering check: these options are refused whatever the GL
            for flag, given in (("--ray", args.ray), ("--plot-cases", args.plot_cases)):
                if given is not None:
                    raise ConfigError("not yet for test sets of several sources", flag)
        renders = (
            args.video is not None
            or bool(args.video_cases)
            or (args.record is not None and args.record_frames_every > 0)
        )
        if gl_problem and renders:
            raise ConfigError(gl_problem, "--video" if args.video is not None else "--record")
        if renders:  # no GL context: one line now, and no output folder
            from saccl.sim.rendering import check_rendering

            check_rendering()
        out = args.out or Path("runs") / "eval" / f"{testset.name}__{_slug(loaded.name)}"
        for flag, folder in (("--out", out), ("--record", args.record), ("--video", args.video)):
            if folder is not None:  # before the evaluation, not after it
                check_writable_dir(folder, flag)
        set_single_thread()  # after loading: a trained policy brings torch
        config = EvalConfig(noise_seeds=args.noise_seeds, progress=not args.no_progress)
        env_for_case = None
        recording = args.record is not None or args.video is not None or bool(args.video_cases)
        if recording:
            from saccl.review.envs import RecordingEnvs  # rerun and imageio: only when recording

            env_for_case = RecordingEnvs(
                loaded.env_config,
                testset,
                record_dir=args.record,
                record_frames_every=args.record_frames_every,
                video_dir=args.video,
                video_cases=video_cases,
                video_fps=args.video_fps,
                video_format=args.video_format,
            )
        if several:
            return _evaluate_multi(args, loaded, testset, out, env_for_case)
        if args.ray is not None:
            if env_for_case is not None:  # built only to check the options; the workers record
                env_for_case.close()
                env_for_case = None
            result = _evaluate_on_ray(args, loaded.name, testset, config, recording, video_cases)
    except user_errors() as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    try:  # a full disk mid-way (a video, a recording, the report): one line naming the file
        if args.ray is None:
            try:
                result = evaluate(loaded, testset, config, env_for_case=env_for_case)
            finally:
                if env_for_case is not None:
                    env_for_case.close()
        write_report(result, out, plot_cases=plot_cases, plots=not args.no_plots)
    except OSError as err:
        print(f"error: {err.filename or out}: {err.strerror or err}", file=sys.stderr)
        return 2
    print(summary_markdown(result))
    print(
        f"{len(result.episodes)} episodes in {result.wall_time_s:.1f} s ({result.episodes_per_s:.2f} episodes/s); wrote {out}"
    )
    return 0


def _evaluate_multi(args, loaded, testset, out, env_for_case=None) -> int:
    """A test set of several (or no) sources: ``saccl.evaluation.multisource``'s metrics per number of sources."""
    from saccl.evaluation.multisource import evaluate_multi, multi_markdown, write_multi

    try:
        episodes, rows, seconds = evaluate_multi(
            loaded.policy,
            testset,
            noise_seeds=args.noise_seeds,
            env_config=loaded.env_config,
            progress=not args.no_progress,
            env_for_case=env_for_case,
        )
    finally:
        if env_for_case is not None:
            env_for_case.close()
    try:
        write_multi(out, loaded.name, testset.name, episodes, rows)
    except OSError as err:
        print(f"error: {err.filename or out}: {err.strerror or err}", file=sys.stderr)
        return 2
    print(multi_markdown(loaded.name, testset.name, rows))
    print(f"{len(episodes)} episodes in {seconds:.1f} s; wrote {out}")
    return 0


def _evaluate_on_ray(args, name, testset, config, recording, video_cases):
    """The same evaluation with the cases on Ray workers (a local Ray unless ``--ray ADDRESS``)."""
    from saccl.evaluation.distributed import RecordOptions, evaluate_distributed, init_ray, require_ray

    ray = require_ray()
    started = init_ray(None if args.ray == "local" else args.ray, num_cpus=args.ray_cpus)
    record = None
    if recording:
        record = RecordOptions(
            record_dir=None if args.record is None else str(args.record.resolve()),
            record_frames_every=args.record_frames_every,
            video_dir=None if args.video is None else str(args.video.resolve()),
            video_cases=tuple(video_cases),
            video_fps=args.video_fps,
            video_format=args.video_format,
        )
    policy = args.policy if not Path(args.policy).exists() else str(Path(args.policy).resolve())
    try:
        return evaluate_distributed(
            policy, testset, config, name=name, num_workers=args.ray_workers, seed=args.seed, record=record
        )
    finally:
        if started:
            ray.shutdown()


def _positions(indices: list[int], chosen: list[int], flag: str) -> list[int]:
    from saccl.config import ConfigError

    missing = [i for i in indices if i not in chosen]
    if missing:
        raise ConfigError(f"test-set indices {missing} are not among the evaluated cases", flag)
    return [chosen.index(i) for i in indices]


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text).strip("_") or "policy"


if __name__ == "__main__":
    sys.exit(main())
